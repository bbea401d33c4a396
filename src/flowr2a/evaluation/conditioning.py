"""Conditioning fidelity: does the decoder follow its reward condition? (FlowR2A's claim is p(a | r): ask for
a reward, get actions that earn it.)

For each reward of the model's variant and each requested value of a sweep, the conditional branch asks
that reward for the value while the other guided rewards stay at r_high (the variant's `guided` subset at
its targets; the target score drawn as in inference); the unconditional branch is all null, as in CFG. The
sampled proposals — all of them, not the selector's pick — are simulated by our scorer and the reward's
achieved value is read from the simulation in the condition's own units (a class value, a score, seconds;
an array's mean over its entries), so a perfectly calibrated decoder lies on the diagonal. Requested bad
values (NC = 0, ttc_time = 0 s, every ego_area flag set) are part of the sweep: a model that follows its
condition must generate them too.

Every point of one batch is decoded in one guided sampling call (its proposals side by side on the
proposal axis, each with its own condition and t_init) and every scene is simulated in one scorer call.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import islice

import numpy as np
import torch
from tqdm import tqdm

from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.data.config import SPLITS
from flowr2a.flow.sampler import SamplingConfig
from flowr2a.models.flowr2a import FlowR2A
from flowr2a.models.reward_encoder import RewardSpec, RewardVariant
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scene_pool import ScenePool
from flowr2a.sim.scorer import score_sets

OUTCOMES = ("pdm_score", "ep", "nc")  # what each point also records beside the swept reward (ep: unmasked)


@dataclass(frozen=True)
class ConditioningConfig:
    split: str = "test"
    num_scenes: int = 200  # the first scenes of the split
    batch_size: int = 8
    proposals: int = 4  # per scene, requested value and t_init
    t_init: tuple[float, ...] = (0.0, 0.7)  # 0: from pure noise (the condition alone); 0.7: anchored
    rewards: tuple[str, ...] = ()  # the rewards swept; empty: every reward of the variant
    continuous: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)  # requested scores
    # Requested constants per array reward (every entry), in its units: ttc_time seconds, ego_area flags.
    arrays: dict[str, tuple[float, ...]] = field(
        default_factory=lambda: {"ttc_time": (0.0, 0.3, 0.6, 0.9, 1.2, 1.5), "ego_area": (0.0, 1.0)}
    )

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ValueError(f"conditioning.split={self.split!r}; allowed: {list(SPLITS)}")
        for key in ("num_scenes", "batch_size", "proposals"):
            if getattr(self, key) < 1:
                raise ValueError(f"conditioning.{key}={getattr(self, key)} must be >= 1")
        if not self.t_init or not all(0.0 <= t < 1.0 for t in self.t_init):
            raise ValueError(f"conditioning.t_init={list(self.t_init)} must be a non-empty list of values in [0, 1)")
        if not self.continuous or not all(0.0 <= v <= 1.0 for v in self.continuous):
            raise ValueError(f"conditioning.continuous={list(self.continuous)} must be values in [0, 1]")

    def swept(self, variant: RewardVariant) -> tuple[str, ...]:
        """The rewards to sweep, checked against the variant (and the array grids) before any work."""
        names = self.rewards or variant.names
        unknown = [name for name in names if name not in variant.names]
        if unknown:
            raise ValueError(
                f"conditioning.rewards names {unknown}, not in reward variant {variant.name!r} {list(variant.names)}"
            )
        missing = [n for n in names if variant.spec(n).kind == "array" and not self.arrays.get(n)]
        if missing:
            raise ValueError(f"conditioning.arrays has no requested values for {missing}; give them in its units")
        return tuple(names)

    def values(self, spec: RewardSpec) -> tuple[float, ...]:
        """The requested values of one reward: every class, the score grid, or the array's constants."""
        if spec.kind == "discrete":
            return tuple(k / (spec.num_classes - 1) for k in range(spec.num_classes))
        if spec.kind == "continuous":
            return tuple(self.continuous)
        return tuple(float(v) for v in self.arrays[spec.name])


@dataclass(frozen=True)
class Point:
    reward: str
    requested: float
    t_init: float


def sweep_points(variant: RewardVariant, cfg: ConditioningConfig) -> list[Point]:
    return [
        Point(name, value, t)
        for name in cfg.swept(variant)
        for value in cfg.values(variant.spec(name))
        for t in cfg.t_init
    ]


@dataclass
class FidelityRecords:
    """Per point, scene and proposal: the swept reward's achieved value and the OUTCOMES, (P, S, N) each."""

    variant: str
    points: list[Point]
    achieved: np.ndarray
    outcomes: dict[str, np.ndarray]


@torch.no_grad()
def propose_points(
    model: FlowR2A, features, points: list[Point], sampling: SamplingConfig, generator: torch.Generator
) -> torch.Tensor:
    """Proposals (B, P, N, 8, 3) of every point in one guided sampling call: the points' conditions and
    t_init side by side on the proposal axis (B, P * N)."""
    batch, n = features.anchor.shape[0], sampling.num_proposals
    highs, nulls, t_inits = [], [], []
    for point in points:
        target_score, _ = sampling.draw_controls(batch, generator)  # (B, N) the r_high score, as in inference
        high, null = model.guidance_conditions(
            target_score.to(features.anchor.device), sampling.guided_rewards, {point.reward: point.requested}
        )  # (B, N, C) each
        highs.append(high)
        nulls.append(null)
        t_inits.append(torch.full((batch, n), point.t_init))
    conditions = (torch.cat(highs, dim=1), torch.cat(nulls, dim=1))  # (B, P * N, C) each
    proposals = model.denoise(features, conditions, torch.cat(t_inits, dim=1), sampling, generator)
    return proposals.reshape(batch, len(points), n, *proposals.shape[2:])  # (B, P, N, 8, 3)


def achieved_values(scene, proposals: np.ndarray, rewards: list[str], scorer: ScorerConfig):
    """One scene (a module-level function for the pool): proposals (P, N, 8, 3), point p sweeping
    rewards[p] -> (achieved (P, N), {outcome: (P, N)}), one scorer call with each point's proposals a set."""
    results = score_sets(scene, [np.asarray(p, dtype=np.float64) for p in proposals], scorer)
    achieved = np.stack([_in_condition_units(getattr(r, name)) for r, name in zip(results, rewards)])
    return achieved, {k: np.stack([getattr(r, k) for r in results]).astype(np.float64) for k in OUTCOMES}


def _in_condition_units(value: np.ndarray) -> np.ndarray:
    """(N,) scalars or (N, ...) arrays -> (N,): an array reward's mean over its entries (seconds, flags)."""
    value = np.asarray(value, dtype=np.float64)
    return value.reshape(len(value), -1).mean(axis=1)


@torch.no_grad()
def measure_fidelity(
    model: FlowR2A,
    dataset: DenseRewardDataset,
    cfg: ConditioningConfig,
    sampling: SamplingConfig,
    scorer: ScorerConfig,
    seed: int,
    pool: ScenePool,
) -> FidelityRecords:
    """The sweep on the split's first `cfg.num_scenes` scenes, `cfg.proposals` proposals per point."""
    points = sweep_points(model.variant, cfg)
    sampling = replace(sampling, num_proposals=cfg.proposals)
    generator = torch.Generator().manual_seed(seed)
    model.eval()
    achieved, outcomes = [], {k: [] for k in OUTCOMES}
    num_batches = -(-min(cfg.num_scenes, len(dataset)) // cfg.batch_size)
    loader = islice(dataset.loader(cfg.batch_size, shuffle=False), num_batches)
    for batch in tqdm(loader, total=num_batches, desc=f"fidelity {len(points)} points", unit="batch"):
        keep = min(cfg.batch_size, cfg.num_scenes - len(achieved))
        features = model.encode_scene(batch)
        proposals = propose_points(model, features, points, sampling, generator).double().cpu().numpy()
        scenes = [dataset.split.scene(i) for i in batch["scene_index"][:keep].tolist()]
        rewards = [p.reward for p in points]
        for scene_achieved, scene_outcomes in pool.map(
            achieved_values, scenes, list(proposals[:keep]), [rewards] * keep, [scorer] * keep
        ):
            achieved.append(scene_achieved)
            for k in OUTCOMES:
                outcomes[k].append(scene_outcomes[k])
    stack = lambda xs: np.stack(xs, axis=1)  # S x (P, N) -> (P, S, N)
    return FidelityRecords(model.variant.name, points, stack(achieved), {k: stack(v) for k, v in outcomes.items()})
