"""Configuration of the dense action-reward dataset: which scenes, how they are labeled and stored, and how
(a, r) pairs are drawn from them. `conf/data/*.yaml` and `conf/pair_draws/*.yaml` hold the same fields.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from flowr2a.config_utils import from_dict
from flowr2a.sim.result import SCALAR_METRICS

SPLITS = ("train", "val", "test")
# The splits of the data config, labeled into one store; the test split is an evaluation knob
# (`evaluation.test_scenes`) with a store of its own (`flowr2a.data.store_keys`).
TRAINING_SPLITS = ("train", "val")


@dataclass(frozen=True)
class SplitConfig:
    num_logs: int  # each log gives world.log.frames_per_log scenes 0.5 s apart


@dataclass(frozen=True)
class DensityConfig:
    """The per-scene 1-D Gaussian KDE over the vocabulary's scores (paper, "Trajectory Sampling")."""

    metric: str = "pdm_score"  # the score whose density rebalances sampling
    bandwidth: str | float = "scott"  # scipy.stats.gaussian_kde bw_method: "scott", "silverman" or a factor


@dataclass(frozen=True)
class DataConfig:
    root: str = "data"  # stores live in <root>/dense_<fingerprint> (train, val) and <root>/test_<fingerprint>
    seed: int = 0  # world seed; the split name also enters every log's random stream
    train: SplitConfig = field(default_factory=lambda: SplitConfig(num_logs=250))
    val: SplitConfig = field(default_factory=lambda: SplitConfig(num_logs=25))
    # GTRS labels normalise EP over the whole scored vocabulary ("batch"); the evaluation is pairwise.
    label_ep_normalisation: str = "batch"
    density: DensityConfig = field(default_factory=DensityConfig)
    store_scenes: bool = True  # keep each Scene (for online labeling in stage 2 and for evaluation)
    verify_checksums: bool = True  # SHA-256 of every stored file when a store is opened

    def __post_init__(self):
        for name in TRAINING_SPLITS:
            if getattr(self, name).num_logs < 1:
                raise ValueError(f"data.{name}.num_logs={getattr(self, name).num_logs} must be >= 1")
        if self.label_ep_normalisation not in ("batch", "pairwise"):
            raise ValueError(
                f"data.label_ep_normalisation={self.label_ep_normalisation!r}; allowed: 'batch', 'pairwise'"
            )
        if self.density.metric not in SCALAR_METRICS:
            raise ValueError(f"data.density.metric={self.density.metric!r}; allowed: {list(SCALAR_METRICS)}")
        bandwidth = self.density.bandwidth
        if not (
            bandwidth in ("scott", "silverman") or (isinstance(bandwidth, (int, float)) and bandwidth > 0)
        ):
            raise ValueError(
                f"data.density.bandwidth={bandwidth!r}; allowed: 'scott', 'silverman' or a positive number"
            )

    @classmethod
    def from_dict(cls, data) -> DataConfig:
        return from_dict(cls, data, "data")


def num_test_logs(test_scenes: int, frames_per_log: int) -> int:
    """The logs of a test split of `test_scenes` scenes (`evaluation.test_scenes`): scenes come whole logs
    at a time, so the count must be a multiple of the log's frames."""
    if test_scenes < 1 or test_scenes % frames_per_log:
        below = max(frames_per_log, test_scenes - test_scenes % frames_per_log)
        raise ValueError(
            f"evaluation.test_scenes={test_scenes} must be a positive multiple of world.log.frames_per_log="
            f"{frames_per_log} (the test split takes whole logs), e.g. {below} or {below + frames_per_log}"
        )
    return test_scenes // frames_per_log


@dataclass(frozen=True)
class PairDrawsConfig:
    """Inverse-density draws of (a, r) pairs: w(s) ~ 1 / (p(s) + eps)^alpha (paper eq. "idsw")."""

    alpha: float = 0.6  # 0: uniform over trajectories; 1: uniform over score bins
    eps: float = 1e-3  # added to the density before inverting
    decoder_draws: int = 20  # pairs per scene for the flow decoder
    selector_draws: int = 20  # a separate draw for the mode selector
    replacement: bool = False  # draws within one scene are distinct trajectories unless True

    def __post_init__(self):
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"pair_draws.alpha={self.alpha} must be in [0, 1]")
        if self.eps <= 0:
            raise ValueError(f"pair_draws.eps={self.eps} must be > 0")
        for name in ("decoder_draws", "selector_draws"):
            if getattr(self, name) < 0:
                raise ValueError(f"pair_draws.{name}={getattr(self, name)} must be >= 0")

    @classmethod
    def from_dict(cls, data) -> PairDrawsConfig:
        return from_dict(cls, data, "pair_draws")


@dataclass(frozen=True)
class ShardSpec:
    """`shard=i/n`: the i-th of n contiguous ranges of a split's logs (0 <= i < n)."""

    index: int
    count: int

    @classmethod
    def parse(cls, text: str | int, num_shards: int | None = None) -> ShardSpec:
        """'i/n', or an index i with `num_shards` n (what Hydra's range() sweeps give: shard=range(0,64))."""
        if num_shards is not None and re.fullmatch(r"\s*\d+\s*", str(text)):
            index, count = int(text), int(num_shards)
        elif match := re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text)):
            index, count = int(match.group(1)), int(match.group(2))
            if num_shards is not None and int(num_shards) != count:
                raise ValueError(f"shard={text!r} disagrees with num_shards={num_shards}; give one of them")
        else:
            raise ValueError(
                f"shard={text!r}: expected 'i/n' with integers 0 <= i < n (e.g. shard=0/4), or an index with "
                "num_shards=n"
            )
        if count < 1 or not 0 <= index < count:
            raise ValueError(f"shard={text!r}: index {index} is out of range 0 .. {count - 1} for n={count}")
        return cls(index, count)

    def logs(self, num_logs: int) -> range:
        if self.count > num_logs:
            raise ValueError(f"shard count n={self.count} exceeds the split's {num_logs} logs")
        return range(self.index * num_logs // self.count, (self.index + 1) * num_logs // self.count)

    @property
    def name(self) -> str:
        return f"shard_{self.index:04d}_of_{self.count:04d}"
