"""Conditioning fidelity: does the decoder follow its reward condition? (FlowR2A's claim is p(a | r): ask for
a reward, get actions that earn it.)

For each reward of the model's variant and each requested value of a sweep, the conditional branch asks
that reward for the value while the other guided rewards stay at r_high (the variant's `guided` subset at
its targets; the target score drawn as in inference); the unconditional branch is all null, as in CFG. The
sampled proposals — all of them, not the selector's pick — are simulated by our scorer and the reward's
achieved value is read from the simulation in the condition's own units (a class value, a score, seconds;
an array's mean over its entries), so a perfectly calibrated decoder lies on the diagonal. Requested bad
values (NC = 0, a TTC contact at 0.5 s, off the drivable area from 1 s on) are part of the sweep: a model
that follows its condition must generate them too. Array rewards are requested as the arrays the simulator
labels (a ttc_time counting down to a contact, ego_area flags from a time on), not as constants that no
trajectory can earn.

Every point of one batch is decoded in one guided sampling call (its proposals side by side on the
proposal axis, each with its own condition and t_init) and every scene is simulated in one scorer call.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import islice

import numpy as np
import torch
from tqdm import tqdm

from flowr2a.data.config import SPLITS
from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.models.flowr2a import FlowR2A
from flowr2a.models.reward_encoder import RewardSpec, RewardVariant
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scene_pool import ScenePool
from flowr2a.sim.scorer import score_sets

OUTCOMES = ("pdm_score", "ep", "nc")  # what each point also records beside the swept reward (ep: unmasked)


PROFILES = ("constant", "contact", "flagged_from")


@dataclass(frozen=True)
class ArraySweep:
    """Requested arrays of one array reward, each from one value: "constant" fills every entry with it;
    "contact" is the ttc_time of a first at-fault contact at that many seconds (the cap before it, counting
    down on the TTC projection grid, 0 from it on: what the simulator labels); "flagged_from" sets every
    ego_area flag from that many seconds on. A null value is the array without an event (the cap, all clear)."""

    profile: str = "constant"
    values: tuple[float | None, ...] = ()

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise ValueError(f"conditioning.arrays profile={self.profile!r}; allowed: {list(PROFILES)}")
        if not self.values:
            raise ValueError(f"conditioning.arrays ({self.profile}) needs values")


@dataclass(frozen=True)
class ConditioningConfig:
    split: str = "test"
    num_scenes: int = 200  # the first scenes of the split
    batch_size: int = 8
    proposals: int = 4  # per scene, requested value and t_init
    t_init: tuple[float, ...] = (0.0, 0.7)  # 0: from pure noise (the condition alone); 0.7: anchored
    rewards: tuple[str, ...] = ()  # the rewards swept; empty: every reward of the variant
    # What the other rewards ask meanwhile: "r_high" (the guided subset at its targets: the swept value in
    # the company inference gives it, where a bad value contradicts the high target score) or "alone" (the
    # swept reward alone: how well the decoder follows that one condition by itself).
    others: str = "r_high"
    # The flow loss's 1 - t clip when the report measures how much of it the condition explains: one value
    # for every model, so that models trained with other clips compare (0.05: the paper's).
    loss_min_denominator: float = 0.05
    continuous: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)  # requested scores
    arrays: dict[str, ArraySweep] = field(
        default_factory=lambda: {
            "ttc_time": ArraySweep("contact", (0.5, 1.0, 2.0, 3.0, None)),
            "ego_area": ArraySweep("flagged_from", (1.0, 2.0, 3.0, None)),
        }
    )

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ValueError(f"conditioning.split={self.split!r}; allowed: {list(SPLITS)}")
        for key in ("num_scenes", "batch_size", "proposals"):
            if getattr(self, key) < 1:
                raise ValueError(f"conditioning.{key}={getattr(self, key)} must be >= 1")
        if not self.t_init or not all(0.0 <= t < 1.0 for t in self.t_init):
            raise ValueError(
                f"conditioning.t_init={list(self.t_init)} must be a non-empty list of values in [0, 1)"
            )
        if self.others not in ("r_high", "alone"):
            raise ValueError(f"conditioning.others={self.others!r}; allowed: 'r_high', 'alone'")
        if not self.continuous or not all(0.0 <= v <= 1.0 for v in self.continuous):
            raise ValueError(f"conditioning.continuous={list(self.continuous)} must be values in [0, 1]")
        arrays = {name: sweep if isinstance(sweep, ArraySweep) else ArraySweep(sweep["profile"], tuple(sweep["values"]))
                  for name, sweep in self.arrays.items()}  # fmt: skip
        object.__setattr__(self, "arrays", arrays)

    def swept(self, variant: RewardVariant) -> tuple[str, ...]:
        """The rewards to sweep, checked against the variant (and the array sweeps) before any work."""
        names = self.rewards or variant.names
        unknown = [name for name in names if name not in variant.names]
        if unknown:
            raise ValueError(
                f"conditioning.rewards names {unknown}, not in reward variant {variant.name!r} {list(variant.names)}"
            )
        missing = [n for n in names if variant.spec(n).kind == "array" and n not in self.arrays]
        if missing:
            raise ValueError(
                f"conditioning.arrays has no requested values for {missing}; give them in its units"
            )
        return tuple(names)


@dataclass(frozen=True)
class Point:
    reward: str
    requested: float  # in the condition's units; an array's mean over its entries
    t_init: float
    label: str  # how the requested value reads: "0.5", "contact 2 s", "none"


def requested_array(
    spec: RewardSpec, sweep: ArraySweep, value: float | None, scorer: ScorerConfig
) -> np.ndarray:
    """One requested array (spec.shape) of an ArraySweep value, on the simulator's time grid."""
    if sweep.profile == "constant":
        return np.full(spec.shape, 0.0 if value is None else float(value))
    if sweep.profile == "contact":
        cap, dt = scorer.ttc_time_horizon, scorer.tracker.dt
        if value is None:
            return np.full(spec.shape, cap)
        grid = scorer.ttc_projection_stride * dt  # s: ttc_time counts down on the projection offsets
        remaining = value - dt * np.arange(1, spec.shape[-1] + 1)  # (40,) s to the contact at each step
        ahead = np.minimum(cap, grid * np.ceil(np.round(remaining / grid, 6)))
        return np.where(remaining > 1e-9, ahead, 0.0)
    steps = spec.shape[0]  # flagged_from: (8, flags) at 0.5, 1.0, ... 4.0 s
    times = scorer.tracker.dt * scorer.tracker.num_steps / steps * np.arange(1, steps + 1)
    flagged = np.zeros(steps, dtype=bool) if value is None else times >= value - 1e-9
    return np.broadcast_to(flagged[:, None], spec.shape).astype(np.float64)


def sweep_requests(variant: RewardVariant, cfg: ConditioningConfig, scorer: ScorerConfig):
    """[(reward, requested value or array, summary, label)] per reward and value, before the t_init axis."""
    out = []
    for name in cfg.swept(variant):
        spec = variant.spec(name)
        if spec.kind == "discrete":
            out += [(name, k / (spec.num_classes - 1), k / (spec.num_classes - 1), f"{k / (spec.num_classes - 1):g}")
                    for k in range(spec.num_classes)]  # fmt: skip
        elif spec.kind == "continuous":
            out += [(name, v, v, f"{v:g}") for v in cfg.continuous]
        else:
            sweep = cfg.arrays[name]
            for value in sweep.values:
                array = requested_array(spec, sweep, value, scorer)
                label = (
                    "none"
                    if value is None
                    else (f"{value:g}" if sweep.profile == "constant" else f"from {value:g} s")
                )
                out.append((name, array, float(array.mean()), label))
    return out


def sweep_points(variant: RewardVariant, cfg: ConditioningConfig, scorer: ScorerConfig):
    """The points (reward x requested value x t_init) and each point's requested value or array."""
    requests = sweep_requests(variant, cfg, scorer)
    points = [Point(name, summary, t, label) for name, _, summary, label in requests for t in cfg.t_init]
    values = [value for _, value, _, _ in requests for _ in cfg.t_init]
    return points, values


@dataclass
class FidelityRecords:
    """Per point, scene and proposal: the swept reward's achieved value and the OUTCOMES, (P, S, N) each."""

    variant: str
    points: list[Point]
    achieved: np.ndarray
    outcomes: dict[str, np.ndarray]
    # The decoder's flow loss on the same scenes' (a, r) draws given every reward and given none
    # (`FlowR2A.condition_use`, batch means): how much of the loss the condition explains.
    condition_use: dict[str, float] = field(default_factory=dict)


@torch.no_grad()
def propose_points(
    model: FlowR2A,
    features,
    points: list[Point],
    values: list,
    sampling: SamplingConfig,
    generator: torch.Generator,
    others: str = "r_high",
) -> torch.Tensor:
    """Proposals (B, P, N, 8, 3) of every point in one guided sampling call: the points' conditions and
    t_init side by side on the proposal axis (B, P * N); `others` as in ConditioningConfig."""
    batch, n = features.anchor.shape[0], sampling.num_proposals
    guided = sampling.guided_rewards if others == "r_high" else ()
    highs, nulls, t_inits = [], [], []
    for point, value in zip(points, values):
        target_score, _ = sampling.draw_controls(batch, generator)  # (B, N) the r_high score, as in inference
        requested = {point.reward: torch.as_tensor(value, dtype=torch.float32)}
        high, null = model.guidance_conditions(
            target_score.to(features.anchor.device), guided, requested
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
    points, values = sweep_points(model.variant, cfg, scorer)
    sampling = replace(sampling, num_proposals=cfg.proposals)
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)  # the loader's (a, r) draws, which the explained-loss figure reads
    model.eval()
    achieved, outcomes, use = [], {k: [] for k in OUTCOMES}, []
    num_batches = -(-min(cfg.num_scenes, len(dataset)) // cfg.batch_size)
    loader = islice(dataset.loader(cfg.batch_size, shuffle=False), num_batches)
    for batch in tqdm(loader, total=num_batches, desc=f"fidelity {len(points)} points", unit="batch"):
        keep = min(cfg.batch_size, cfg.num_scenes - len(achieved))
        features = model.encode_scene(batch)
        generator_use = torch.Generator().manual_seed(len(use))
        losses = model.condition_use(features, batch, generator_use, cfg.loss_min_denominator)
        use.append({k: float(v) for k, v in losses.items() if k != "condition_gain"})
        proposals = propose_points(model, features, points, values, sampling, generator, cfg.others)
        proposals = proposals.double().cpu().numpy()  # (B, P, N, 8, 3)
        scenes = [dataset.split.scene(i) for i in batch["scene_index"][:keep].tolist()]
        rewards = [p.reward for p in points]
        for scene_achieved, scene_outcomes in pool.map(
            achieved_values, scenes, list(proposals[:keep]), [rewards] * keep, [scorer] * keep
        ):
            achieved.append(scene_achieved)
            for k in OUTCOMES:
                outcomes[k].append(scene_outcomes[k])
    stack = lambda xs: np.stack(xs, axis=1)  # S x (P, N) -> (P, S, N)
    given, null = (float(np.mean([u[k] for u in use])) for k in ("flow_given_r", "flow_null_r"))
    use_summary = {"flow_given_r": given, "flow_null_r": null, "condition_gain": 1 - given / null}
    return FidelityRecords(
        model.variant.name, points, stack(achieved), {k: stack(v) for k, v in outcomes.items()}, use_summary
    )
