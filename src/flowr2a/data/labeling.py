"""Label one log: simulate and score every vocabulary entry and the human trajectory in each of its scenes,
and build the model inputs and targets beside them. Pure function of (configs, vocabulary, log index)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from flowr2a.data.config import SPLITS, TRAINING_SPLITS, DataConfig
from flowr2a.data.density import score_density
from flowr2a.data.features import FeatureConfig, build_features
from flowr2a.data.label_schema import encode
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference_planner import planned_log
from flowr2a.sim.scorer import score_sets
from flowr2a.world.config import WorldConfig
from flowr2a.world.scene import Scene

SCENE_PREFIX = "scene/"  # chunk keys of stored scenes: scene/<frame>/<field>
IDENTIFIER_DTYPES = {
    "token": np.dtype("S16"),
    "scene_type": np.dtype("S32"),
    "frame_index": np.dtype(np.int16),
    "log_index": np.dtype(np.int32),
}


@dataclass(frozen=True)
class LabelJob:
    """Everything that determines the labels (its fingerprints name the stores, `flowr2a.data.store_keys`)."""

    world: WorldConfig
    sim: ScorerConfig
    features: FeatureConfig
    data: DataConfig
    test_logs: int  # the test split's logs: evaluation.test_scenes / world.log.frames_per_log

    @property
    def label_scorer(self) -> ScorerConfig:
        return dataclasses.replace(self.sim, ep_normalisation=self.data.label_ep_normalisation)

    def num_logs(self, split: str) -> int:
        """The logs of `split`: the data config's for train and val, the evaluation's for test."""
        if split == "test":
            return self.test_logs
        if split not in TRAINING_SPLITS:
            raise ValueError(f"unknown split {split!r}; allowed: {list(SPLITS)}")
        return getattr(self.data, split).num_logs


def label_scene(scene: Scene, vocab: np.ndarray, job: LabelJob) -> dict[str, np.ndarray]:
    """Encoded labels, density, inputs, targets and identifiers of one scene (no leading axis)."""
    scorer = job.label_scorer
    # (V,) metrics, V x (40 | 8, 2) arrays; and the logged 8 poses at 0.5 s, as NAVSIM scores the human,
    # as a set of its own (alone, its batch-normalised EP equals the pairwise one: the normaliser is the
    # max of the reference plan and itself), simulated in the same batch.
    vocab_result, human_result = score_sets(scene, [vocab, scene.human_poses[None]], scorer)
    row = {f"vocab.{k}": v for k, v in encode(vocab_result, packed=True).items()}
    row.update({f"human.{k}": v[0] for k, v in encode(human_result, packed=False).items()})
    row["vocab.density"] = score_density(getattr(vocab_result, job.data.density.metric), job.data.density)
    row.update(build_features(scene, job.features))
    for name in ("token", "scene_type", "frame_index"):
        row[name] = np.array(getattr(scene, name), dtype=IDENTIFIER_DTYPES[name])
    return row


def label_log(split: str, log_index: int, vocab: np.ndarray, job: LabelJob) -> dict[str, np.ndarray]:
    """All scenes of one log stacked on a leading (frames,) axis, plus the scenes' own arrays if stored."""
    scenes = planned_log(job.world, job.data.seed, split, log_index, job.sim)
    rows = [label_scene(scene, vocab, job) for scene in scenes]
    chunk = {key: np.stack([row[key] for row in rows]) for key in rows[0]}
    chunk["log_index"] = np.full(len(scenes), log_index, dtype=IDENTIFIER_DTYPES["log_index"])
    if job.data.store_scenes:
        for frame, scene in enumerate(scenes):
            chunk.update({f"{SCENE_PREFIX}{frame}/{k}": v for k, v in scene.to_arrays().items()})
    return chunk
