"""A map-style torch Dataset over one labeled split: per scene its model inputs and targets, plus two
inverse-density draws of (a, r) pairs from the vocabulary, one for the flow decoder and one for the mode
selector. Batches are gathered in one vectorised read (`__getitems__`) instead of item by item, as numpy
arrays; `loader()` turns them into tensors in the consuming process."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from flowr2a.data.config import PairDrawsConfig
from flowr2a.data.label_schema import BINARY, METRICS, bits_at, decode
from flowr2a.data.pair_draws import draw_pairs
from flowr2a.data.store import SplitStore
from flowr2a.data.vocabulary import gtrs_view

# Batch keys say what a model may consume: `input/...` (what the planner sees), `target/...` (ground truth
# for losses), `decoder/...` and `selector/...` (the drawn (a, r) pairs), `human/...` (the human's labels),
# and, only when asked for (`vocab_metrics`), `vocab/<metric>` (B, V): the labels of every vocabulary entry.
INPUT_FIELDS = ("bev_input", "ego_status", "command")
TARGET_FIELDS = ("bev_semantic", "agent_boxes", "agent_valid", "human_poses")
DRAWS = ("decoder", "selector")


class DenseRewardDataset(Dataset):
    def __init__(
        self,
        split: SplitStore,
        vocab: np.ndarray,
        pair_draws: PairDrawsConfig,
        vocab_metrics: tuple[str, ...] = (),
    ):
        self.split = split
        self.pair_draws = pair_draws
        self.vocab_metrics = check_vocab_metrics(vocab_metrics)  # labels of the whole vocabulary per scene
        self.vocab_poses = np.ascontiguousarray(gtrs_view(vocab))  # (V, 8, 3) at 0.5 s; checks the shape
        stored = split.shards[0].arrays["vocab.density"].shape[1]
        if stored != len(vocab):
            raise ValueError(
                f"the store's labels cover {stored} vocabulary entries, the vocabulary has {len(vocab)}"
            )

    def __len__(self) -> int:
        return len(self.split)

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in self.__getitems__([index]).items()}

    def __getitems__(self, indices) -> dict[str, np.ndarray]:
        scenes = np.asarray(indices, dtype=np.int64)  # (B,)
        batch = {f"input/{name}": _standard(self.split.gather(name, scenes)) for name in INPUT_FIELDS}
        batch.update({f"target/{name}": _standard(self.split.gather(name, scenes)) for name in TARGET_FIELDS})
        batch["scene_index"] = scenes
        draws = draw_pairs(self.split.gather("vocab.density", scenes), self.pair_draws)
        for prefix, entries in zip(DRAWS, draws):
            batch[f"{prefix}/index"] = entries  # (B, n)
            batch[f"{prefix}/trajectory"] = self.vocab_poses[entries]  # (B, n, 8, 3)
            for metric in METRICS:
                batch[f"{prefix}/{metric}"] = _standard(self.vocab_labels(metric, scenes, entries))
        for metric in METRICS:
            batch[f"human/{metric}"] = _standard(decode(metric, self.split.gather(f"human.{metric}", scenes)))
        for metric in self.vocab_metrics:
            batch[f"vocab/{metric}"] = _standard(self.all_vocab_labels(metric, scenes))
        return batch

    def all_vocab_labels(self, metric: str, scenes: np.ndarray) -> np.ndarray:
        """Decoded labels (B, V, ...) of every vocabulary entry in `scenes` (B,), whole rows read at once."""
        stored = self.split.gather(f"vocab.{metric}", scenes)  # (B, V, ...), binary: (B, ceil(V / 8)) bytes
        if metric in BINARY:  # np.packbits order: entry 8k is the most significant bit of byte k
            return np.unpackbits(stored, axis=-1, count=len(self.vocab_poses)).astype(np.float32)
        return decode(metric, stored)

    def vocab_labels(self, metric: str, scenes: np.ndarray, entries: np.ndarray) -> np.ndarray:
        """Decoded labels (B, n, ...) of vocabulary entries `entries` (B, n) in `scenes` (B,)."""
        name = f"vocab.{metric}"
        if metric in BINARY:
            packed = self.split.gather_entries(name, scenes, entries >> 3)  # (B, n) bytes holding the bits
            return bits_at(packed, entries).astype(np.float32)
        return decode(metric, self.split.gather_entries(name, scenes, entries))

    def loader(self, batch_size: int, shuffle: bool, num_workers: int = 0, **kwargs) -> TensorBatchLoader:
        """A DataLoader of tensor batches that keeps the batched reads (no per-item collation)."""
        return TensorBatchLoader(
            self,
            batch_size=batch_size,
            shuffle=shuffle,
            num_workers=num_workers,
            collate_fn=_keep_batch,
            **kwargs,
        )


def check_vocab_metrics(metrics) -> tuple[str, ...]:
    metrics = tuple(metrics)
    unknown = sorted(set(metrics) - set(METRICS))
    if unknown:
        raise ValueError(f"vocabulary labels {unknown} are not stored metrics; allowed: {list(METRICS)}")
    return metrics


class TensorBatchLoader(DataLoader):
    """Workers send numpy batches, which become tensors here, in the consuming process: one pickle per batch
    instead of one shared-memory handle per tensor (~110 fields: 6x the batches/s with 2 workers)."""

    def __iter__(self):
        for batch in super().__iter__():
            yield {name: torch.from_numpy(array) for name, array in batch.items()}


def _keep_batch(batch):
    return batch


def _standard(array: np.ndarray) -> np.ndarray:
    """float32 for scores, int64 for codes and steps (what torch losses and embeddings take)."""
    if array.dtype in (np.float16, np.float64):
        return array.astype(np.float32)
    if array.dtype in (np.int8, np.int16, np.int32, np.uint16):
        return array.astype(np.int64)
    return np.ascontiguousarray(array)
