"""Power before compute: the seeds x test scenes a comparison needs for a CI half-width, and their price.

From a pilot's (seeds, scenes) matrices the comparison's variance components are estimated as its interval
uses them (`statistics`: the per-seed differences' components for a seed-paired design; each side's seed and
residual components and the per-scene differences' scene component for an independent one). The half-width
that n seeds per side and S test scenes would give is the interval's own formula with every mean square at
its expectation:

    seed part  = sum over sides of (s_seed^2 / n + s_res^2 / (n S)),  n - 1 df per side (pooled: Welch)
    scene part = s_scene^2 / S,                                        S - 1 df
    half-width = t(df) sqrt(seed part + scene part),  df = the parts' share-weighted harmonic mean

so more scenes shrink only the scene and residual terms, never the seed term: a comparison whose seeds
dominate needs seeds. The plan is the cheapest (n, S) reaching the target over a ladder of test-split sizes,
priced from the recorded runs: training seconds per new model, evaluation seconds per test scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.reports.statistics import Interval, Part, interval_of
from flowr2a.reports.variance_components import scene_difference_variance, two_way, welch_satterthwaite

SCENE_LADDER = (200, 500, 1000, 2000, 5000, 10000)  # test-split sizes a plan may choose (scenes)
MAX_SEEDS = 2000  # per side: a plan that needs more says so


@dataclass(frozen=True)
class Components:
    """A comparison's variance components (points^2), as its interval estimates them."""

    paired: bool
    seed: tuple[float, ...]  # s_seed^2: of the per-seed differences (paired) or of each side
    residual: tuple[float, ...]  # s_res^2, likewise
    scene: float  # s_scene^2 of the differences (paired) or of the per-scene differences
    # 95 % CI of each s_seed^2 (`TwoWay.seed_variance_interval`)
    seed_intervals: tuple[tuple[float, float], ...] = ()

    def expected_interval(self, seeds: int, scenes: int) -> Interval:
        """The interval n seeds per side and S scenes would give with every mean square at its expectation."""
        terms = [(s / seeds + r / (seeds * scenes), seeds - 1) for s, r in zip(self.seed, self.residual)]
        seed_part = Part(sum(v for v, _ in terms), welch_satterthwaite(terms))
        return interval_of(0.0, seed_part, Part(self.scene / scenes, scenes - 1), True)

    def half_width(self, seeds: int, scenes: int) -> float:
        return self.expected_interval(seeds, scenes).half_width


def components_of(a: np.ndarray, b: np.ndarray, paired: bool) -> Components | None:
    """The components of `a - b` (two (seeds, scenes) matrices over the same scenes) for its design; None
    where a side has one seed (it has no seed term to plan from)."""
    if paired:
        anova = two_way(np.asarray(a) - np.asarray(b))
        if anova.seeds < 2:
            return None
        return Components(True, (anova.seed_variance,), (anova.residual_variance,), anova.scene_variance,
                          (anova.seed_variance_interval(),))  # fmt: skip
    sides = [two_way(side) for side in (a, b)]
    if any(side.seeds < 2 for side in sides):
        return None
    return Components(
        False, tuple(s.seed_variance for s in sides), tuple(s.residual_variance for s in sides),
        max(0.0, scene_difference_variance(a, b)), tuple(s.seed_variance_interval() for s in sides),
    )  # fmt: skip


@dataclass(frozen=True)
class Prices:
    """What one more seed costs, from the recorded runs (seconds of the runs as they ran)."""

    training_seconds: float  # training every model a seed needs (1 model where both sides share it)
    evaluation_seconds_per_scene: float  # evaluating both sides of one seed, per test scene


@dataclass(frozen=True)
class Plan:
    target: float  # the half-width asked for (points)
    seeds: int | None  # per side; None where MAX_SEEDS do not reach the target
    scenes: int | None
    half_width: float | None
    training_seconds: float = 0.0
    evaluation_seconds: float = 0.0

    @property
    def seconds(self) -> float:
        return self.training_seconds + self.evaluation_seconds


def plan(
    components: Components, target: float, prices: Prices, have_seeds: int, have_scenes: int,
    checkpoints_here: bool = False,
) -> Plan:  # fmt: skip
    """The cheapest seeds x scenes whose expected half-width is at most `target`, over SCENE_LADDER (and the
    split in use), the runs already made counted as made; a new split size re-evaluates the existing seeds,
    retraining their models unless `checkpoints_here`."""
    best = None
    for scenes in sorted({have_scenes, *SCENE_LADDER}):
        seeds = _fewest_seeds(components, target, scenes, max(2, have_seeds))
        if seeds is None:
            continue
        retrain = 0 if scenes == have_scenes or checkpoints_here else have_seeds
        training = prices.training_seconds * (max(0, seeds - have_seeds) + retrain)
        new_evaluations = seeds if scenes != have_scenes else max(0, seeds - have_seeds)
        evaluation = prices.evaluation_seconds_per_scene * scenes * new_evaluations
        candidate = Plan(target, seeds, scenes, components.half_width(seeds, scenes), training, evaluation)
        if best is None or candidate.seconds < best.seconds:
            best = candidate
    return best or Plan(target, None, None, None)


def _fewest_seeds(components: Components, target: float, scenes: int, low: int) -> int | None:
    """The fewest seeds (>= low) reaching `target` at `scenes` (the half-width falls with the seeds)."""
    if components.half_width(MAX_SEEDS, scenes) > target:
        return None
    if components.half_width(low, scenes) <= target:
        return low
    high = MAX_SEEDS
    while high - low > 1:  # half_width(low) > target >= half_width(high)
        middle = (low + high) // 2
        low, high = (low, middle) if components.half_width(middle, scenes) <= target else (middle, high)
    return high
