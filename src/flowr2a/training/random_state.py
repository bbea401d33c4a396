"""Every random stream of a fit in its checkpoints, so that a cut-off training resumes bit for bit.

Lightning restores the weights, the optimisers, the schedulers and the loops from a checkpoint, not the
random streams: the pair draws, the loaders' shuffling (and their workers' seeds), dropout and stage 2's
proposals all come from torch's (and numpy's, Python's) global generators, which a resumed fit would
start afresh. `RandomState` saves them with each checkpoint and puts them back where the uninterrupted fit
stood when it saved: at the start of the next training epoch. Not earlier: the resumed fit's sanity
validation draws pairs too, which the uninterrupted fit never did at that point.
"""

from __future__ import annotations

import random

import lightning as L
import numpy as np
import torch


class RandomState(L.Callback):
    def __init__(self):
        self.pending: dict | None = None  # the states loaded from a checkpoint, put back at the next epoch

    def state_dict(self) -> dict:
        """The generators as they stand now (Lightning calls this when it writes a checkpoint)."""
        # Tensors and plain types only: a checkpoint stays loadable with torch.load(weights_only=True).
        name, keys, position, has_gauss, gauss = np.random.get_state()
        numpy = (name, torch.from_numpy(keys.astype(np.int64)), position, has_gauss, gauss)
        state = {"torch": torch.get_rng_state(), "numpy": numpy, "python": random.getstate()}
        if torch.cuda.is_available() and torch.cuda.is_initialized():
            state["cuda"] = torch.cuda.get_rng_state_all()
        return state

    def load_state_dict(self, state_dict: dict) -> None:
        self.pending = state_dict

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.pending is None:
            return
        torch.set_rng_state(self.pending["torch"])
        name, keys, position, has_gauss, gauss = self.pending["numpy"]
        np.random.set_state((name, keys.numpy().astype(np.uint32), position, has_gauss, gauss))
        random.setstate(self.pending["python"])
        if "cuda" in self.pending and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(self.pending["cuda"])
        self.pending = None
