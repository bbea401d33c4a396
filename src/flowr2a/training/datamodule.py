"""The LightningDataModule of the dense action-reward dataset: labels whatever is missing (once, on the
main process), then serves the train / val / test splits of the stores that the configuration addresses
(the training store for train and val, the store of `evaluation.test_scenes` for test).

Stage 2 (`flowr2a.training.stages`) reads other draws than stage 1: no decoder pairs, and
`stage2_vocab_draws` vocabulary trajectories for the selector, over `stage2_scene_fraction` of the scenes.
The loaders are rebuilt every epoch (Trainer(reload_dataloaders_every_n_epochs=1)) and pick the draws of
the epoch's stage. The module's online labels read the scenes, the evaluation scorer and the scoring pool
from here. Baseline planners read, in their `setup`, the vocabulary (`vocabulary_poses`), the train split's
human trajectories (`human_trajectories`) and ask for the labels of the whole vocabulary in every batch
(`serve_vocab_labels`).
"""

from __future__ import annotations

import dataclasses

import lightning as L
import numpy as np
from torch.utils.data import RandomSampler

from flowr2a.data.config import SPLITS, PairDrawsConfig
from flowr2a.data.dataset import DenseRewardDataset, TensorBatchLoader, check_vocab_metrics
from flowr2a.data.labeling import LabelJob
from flowr2a.data.pipeline import ensure_labeled, open_store_split
from flowr2a.data.vocabulary import VocabConfig, gtrs_view
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scene_pool import ScenePool
from flowr2a.training.stages import StagesConfig
from flowr2a.world.scene import Scene


class DenseRewardDataModule(L.LightningDataModule):
    def __init__(
        self,
        job: LabelJob,
        vocab: VocabConfig,
        pair_draws: PairDrawsConfig,
        batch_size: int,
        num_workers: int = 0,
        label_workers: int = 1,
        stages: StagesConfig | None = None,
    ):
        super().__init__()
        if batch_size < 1 or num_workers < 0 or label_workers < 1:
            raise ValueError(
                f"batch_size={batch_size} (>= 1), num_workers={num_workers} (>= 0), "
                f"label_workers={label_workers} (>= 1)"
            )
        self.job, self.vocab_cfg, self.pair_draws = job, vocab, pair_draws
        self.stages = stages or StagesConfig()
        self.stage2_pair_draws = dataclasses.replace(
            pair_draws, decoder_draws=0, selector_draws=self.stages.stage2_vocab_draws
        )
        self.batch_size, self.num_workers, self.label_workers = batch_size, num_workers, label_workers
        self.datasets: dict[str, DenseRewardDataset] = {}
        self.vocab = None
        # `vocab/<metric>` (B, V) in every batch (serve_vocab_labels)
        self.vocab_metrics: tuple[str, ...] = ()
        self.scene_pool = ScenePool(label_workers)  # scores stage 2's online labels

    def teardown(self, stage: str) -> None:
        self.scene_pool.close()

    @property
    def scorer(self) -> ScorerConfig:
        """The evaluation's scorer (EP normalised pairwise), which also labels stage 2 online."""
        return self.job.sim

    def scenes(self, split: str, scene_index) -> list[Scene]:
        """The stored scenes of a batch's `scene_index` (B,)."""
        return [self.datasets[split].split.scene(int(i)) for i in scene_index]

    def vocabulary_poses(self) -> np.ndarray:
        """(V, 8, 3) float32: the vocabulary at 0.5 s, as the batches' trajectories (after `setup`)."""
        return np.ascontiguousarray(gtrs_view(self.vocab), dtype=np.float32)

    def human_trajectories(self, split: str = "train") -> np.ndarray:
        """(N, 8, 3) float32: the human trajectory (`target/human_poses`) of every scene of `split`."""
        return self.datasets[split].split.column("human_poses").astype(np.float32)

    def serve_vocab_labels(self, metrics) -> None:
        """From now on every batch also holds `vocab/<metric>` (B, V) for each of `metrics`."""
        self.vocab_metrics = check_vocab_metrics(metrics)
        for dataset in self.datasets.values():
            dataset.vocab_metrics = self.vocab_metrics

    def prepare_data(self) -> None:
        # Lightning calls this on one process per node: labeling never runs twice at once on a machine.
        ensure_labeled(self.job, self.vocab_cfg, SPLITS, self.label_workers)

    def setup(self, stage: str | None = None) -> None:
        for split in SPLITS:
            if split not in self.datasets:
                store, self.vocab = open_store_split(self.job, self.vocab_cfg, split)
                self.datasets[split] = DenseRewardDataset(
                    store, self.vocab, self.pair_draws, self.vocab_metrics
                )

    def _loader(self, split: str, shuffle: bool) -> TensorBatchLoader:
        dataset, order = self.datasets[split], None
        if self.trainer is not None and self.stages.stage_of(self.trainer.current_epoch) == 2:
            dataset = DenseRewardDataset(
                dataset.split, self.vocab, self.stage2_pair_draws, self.vocab_metrics
            )
            # Online labeling is stage 2's cost: an epoch labels a share of the scenes (training: a new
            # random share each epoch; validation: the same first scenes every epoch).
            count = max(1, round(self.stages.stage2_scene_fraction * len(dataset)))
            order = RandomSampler(dataset, num_samples=count) if shuffle else range(count)
        return dataset.loader(
            self.batch_size,
            shuffle=shuffle and order is None,
            sampler=order,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> TensorBatchLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> TensorBatchLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> TensorBatchLoader:
        return self._loader("test", shuffle=False)
