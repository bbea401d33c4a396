"""A map-style torch Dataset over one labeled split: per scene its model inputs and targets, plus two
inverse-density draws of (a, r) pairs from the vocabulary, one for the flow decoder and one for the mode
selector. Batches are gathered in one vectorised read (`__getitems__`) instead of item by item."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from flowr2a.data.config import SamplerConfig
from flowr2a.data.label_schema import BINARY, METRICS, bits_at, decode
from flowr2a.data.sampler import draw_pairs
from flowr2a.data.store import SplitStore

SCENE_FIELDS = (
    "bev_input",
    "ego_status",
    "command",
    "bev_semantic",
    "agent_boxes",
    "agent_valid",
    "human_poses",
)
DRAWS = ("decoder", "selector")


class DenseRewardDataset(Dataset):
    def __init__(self, split: SplitStore, vocab: np.ndarray, sampler: SamplerConfig):
        self.split = split
        self.sampler = sampler
        self.vocab_poses = torch.from_numpy(np.ascontiguousarray(vocab[:, 4::5]))  # (V, 8, 3) at 0.5 s
        stored = split.shards[0].arrays["vocab.density"].shape[1]
        if stored != len(vocab):
            raise ValueError(
                f"the store's labels cover {stored} vocabulary entries, the vocabulary has {len(vocab)}"
            )

    def __len__(self) -> int:
        return len(self.split)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([index]).items()}

    def __getitems__(self, indices) -> dict[str, torch.Tensor]:
        scenes = np.asarray(indices, dtype=np.int64)  # (B,)
        batch = {name: _tensor(self.split.gather(name, scenes)) for name in SCENE_FIELDS}
        batch["scene_index"] = torch.from_numpy(scenes)
        draws = draw_pairs(self.split.gather("vocab.density", scenes), self.sampler)
        for prefix, entries in zip(DRAWS, draws):
            batch[f"{prefix}/index"] = torch.from_numpy(entries)  # (B, n)
            batch[f"{prefix}/trajectory"] = self.vocab_poses[batch[f"{prefix}/index"]]  # (B, n, 8, 3)
            for metric in METRICS:
                batch[f"{prefix}/{metric}"] = _tensor(self.vocab_labels(metric, scenes, entries))
        for metric in METRICS:
            batch[f"human/{metric}"] = _tensor(decode(metric, self.split.gather(f"human.{metric}", scenes)))
        return batch

    def vocab_labels(self, metric: str, scenes: np.ndarray, entries: np.ndarray) -> np.ndarray:
        """Decoded labels (B, n, ...) of vocabulary entries `entries` (B, n) in `scenes` (B,)."""
        name = f"vocab.{metric}"
        if metric in BINARY:
            packed = self.split.gather_entries(name, scenes, entries >> 3)  # (B, n) bytes holding the bits
            return bits_at(packed, entries).astype(np.float32)
        return decode(metric, self.split.gather_entries(name, scenes, entries))

    def loader(self, batch_size: int, shuffle: bool, num_workers: int = 0, **kwargs) -> DataLoader:
        """A DataLoader that keeps the batched reads (no per-item collation)."""
        return DataLoader(
            self,
            batch_size=batch_size,
            shuffle=shuffle,
            num_workers=num_workers,
            collate_fn=_keep_batch,
            **kwargs,
        )


def _keep_batch(batch):
    return batch


def _tensor(array: np.ndarray) -> torch.Tensor:
    if array.dtype in (np.float16, np.float64):
        array = array.astype(np.float32)
    elif array.dtype in (np.int8, np.int16, np.int32, np.uint16):
        array = array.astype(np.int64)
    return torch.from_numpy(np.ascontiguousarray(array))
