"""The one LightningModule base every planner trains under: steps, logging, AdamW with a warm-up + cosine
schedule, and the data the planner takes from the data module. A planner's module says only what differs:
how it is built from the config (`from_config`), its losses (`losses`), its epochs (`total_epochs`) and, if
it has stages, their log prefix and LR schedule (`log_prefix`, `lr_factor`). The model itself is plain torch
(`flowr2a.models.<name>`, the `flowr2a.models.planner.Planner` contract), as in NAVSIM's agent contract.

Data a model needs from the DenseRewardDataModule (the vocabulary, the train split's human trajectories,
online labels of its own proposals) reaches it one way: Lightning calls `setup` after the data module's own
setup and before any loader is built, and `setup` hands the data module to `attach_data`, which keeps an
`OnlineLabeler` (`self.online`) for every planner and lets a planner take anything else it needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import lightning as L
import torch
from omegaconf import DictConfig

from flowr2a.training.online_labels import OnlineLabeler


@dataclass(frozen=True)
class OptimConfig:
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_fraction: float = 0.03  # of each stage's steps, at least one step
    min_lr: float = 1e-6

    def __post_init__(self):
        if self.lr <= 0 or not 0 <= self.warmup_fraction < 1 or self.min_lr < 0:
            raise ValueError(
                f"optim: lr={self.lr} > 0, warmup_fraction={self.warmup_fraction} in [0, 1), min_lr >= 0"
            )


def warmup_cosine(step: int, total: int, warmup_fraction: float, floor: float) -> float:
    """LR factor of a linear warm-up, then a cosine decay from 1 to `floor`, over `total` steps."""
    warmup = max(1, int(warmup_fraction * total))
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress))


class PlannerModule(L.LightningModule):
    """Subclasses set `self.model` and `self.optim` (an OptimConfig) and implement `from_config`, `losses`
    and `total_epochs`; each calls `save_hyperparameters()` in its own `__init__`, so that a checkpoint
    holds that planner's plain-dict arguments."""

    online: OnlineLabeler | None = None  # set by attach_data: the scenes, scorer and pool of online labels

    @classmethod
    def from_config(cls, cfg: DictConfig) -> PlannerModule:
        """The module of a resolved run config."""
        raise NotImplementedError

    @property
    def total_epochs(self) -> int:
        """The Trainer's max_epochs."""
        raise NotImplementedError

    def apply_inference_knobs(self, model: dict) -> None:
        """Take the inference-only keys of a `model` config node (a command line's: the registry entry's
        `inference_keys`) into the trained model; a planner without such keys has nothing to take."""

    # ------------------------------------------------------------------------------------- data
    def setup(self, stage: str) -> None:
        data = getattr(self.trainer, "datamodule", None)
        if data is not None:
            self.attach_data(data, fit=stage == "fit")

    def attach_data(self, data, fit: bool) -> None:
        """Take what the planner needs from the set-up DenseRewardDataModule `data`; `fit`: before training.
        Subclasses that need more call this first."""
        self.online = OnlineLabeler.of(data)

    def online_labeler(self) -> OnlineLabeler:
        if self.online is None:
            raise RuntimeError(
                f"{type(self).__name__} labels its proposals online: fit with datamodule= (or attach_data)"
            )
        return self.online

    # ----------------------------------------------------------------------------------- steps
    def losses(self, batch: dict[str, torch.Tensor], split: str = "train") -> dict[str, torch.Tensor]:
        """The loss terms on a batch of `split`, with the optimised sum under `total`."""
        raise NotImplementedError

    def training_step(self, batch, batch_index):
        losses = self.losses(batch, "train")
        self.log_losses(losses, "train", len(batch["scene_index"]))
        return losses["total"]

    def validation_step(self, batch, batch_index):
        self.log_losses(self.losses(batch, "val"), "val", len(batch["scene_index"]))

    def log_prefix(self, split: str) -> str:
        return f"{split}/"

    def log_losses(self, losses: dict[str, torch.Tensor], split: str, batch_size: int) -> None:
        prefix = self.log_prefix(split)
        self.log_dict({prefix + k: v for k, v in losses.items()}, batch_size=batch_size)
        self.log(f"{split}_loss", losses["total"], prog_bar=True, batch_size=batch_size)

    # ------------------------------------------------------------------------------ optimisation
    def lr_factor(self, estimated_steps: int):
        """step -> LR factor over the fit's `estimated_steps` (Lightning's estimate): one warm-up + cosine."""
        floor = self.optim.min_lr / self.optim.lr
        return lambda step: warmup_cosine(step, estimated_steps, self.optim.warmup_fraction, floor)

    def configure_optimizers(self):
        optimiser = torch.optim.AdamW(
            self.parameters(), lr=self.optim.lr, weight_decay=self.optim.weight_decay
        )
        estimate = max(1, int(self.trainer.estimated_stepping_batches))
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, self.lr_factor(estimate))
        return {"optimizer": optimiser, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
