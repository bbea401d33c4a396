"""The LightningDataModule of the dense action-reward dataset: labels whatever is missing (once, on the
main process), then serves the train / val / test splits of the store that the configuration addresses."""

from __future__ import annotations

import lightning as L

from flowr2a.data.config import SPLITS, SamplerConfig
from flowr2a.data.dataset import DenseRewardDataset, TensorBatchLoader
from flowr2a.data.labeling import LabelJob
from flowr2a.data.pipeline import ensure_labeled, open_store_split
from flowr2a.data.vocabulary import VocabConfig


class DenseRewardDataModule(L.LightningDataModule):
    def __init__(
        self,
        job: LabelJob,
        vocab: VocabConfig,
        sampler: SamplerConfig,
        batch_size: int,
        num_workers: int = 0,
        label_workers: int = 1,
    ):
        super().__init__()
        if batch_size < 1 or num_workers < 0 or label_workers < 1:
            raise ValueError(
                f"batch_size={batch_size} (>= 1), num_workers={num_workers} (>= 0), "
                f"label_workers={label_workers} (>= 1)"
            )
        self.job, self.vocab_cfg, self.sampler = job, vocab, sampler
        self.batch_size, self.num_workers, self.label_workers = batch_size, num_workers, label_workers
        self.datasets: dict[str, DenseRewardDataset] = {}
        self.vocab = None

    def prepare_data(self) -> None:
        # Lightning calls this on one process per node: labeling never runs twice at once on a machine.
        ensure_labeled(self.job, self.vocab_cfg, SPLITS, self.label_workers)

    def setup(self, stage: str | None = None) -> None:
        for split in SPLITS:
            if split not in self.datasets:
                store, self.vocab = open_store_split(self.job, self.vocab_cfg, split)
                self.datasets[split] = DenseRewardDataset(store, self.vocab, self.sampler)

    def _loader(self, split: str, shuffle: bool) -> TensorBatchLoader:
        return self.datasets[split].loader(
            self.batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> TensorBatchLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> TensorBatchLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> TensorBatchLoader:
        return self._loader("test", shuffle=False)
