"""The trajectory vocabulary: V four-second ego trajectories, k-means centres of expert and perturbed
expert trajectories (paper, "Dense Action-Reward Pairs"; GTRS, docs/method.md §3).

Convention (GTRS): float32 (V, 40, 3) = (x, y, heading) at t = 0.1 ... 4.0 s (10 Hz) in the ego rear-axle
frame at t0; `gtrs_view` gives the (V, 8, 3) poses at 0.5 s that planners output and are compared on.

1. Source: the logged human futures of generated scenes of a split of the vocabulary's own ("vocab"), so
   it never sees a train/val/test log. Logs are cut into more frames than the world's default, since a
   log's simulation is the cost and every extra 0.5 s frame adds a trajectory almost for free.
2. Perturbations of each human trajectory, kinematically sensible (forward only, headings tangent to the
   path): a new progress profile along the logged path (speed scaling, or a constant acceleration from
   the logged speed, which includes stopping), a curvature bias (a yaw-rate change), and a smooth lateral
   ramp (lane change or nudge). Plus generic motion primitives at logged speeds, so that hard stops,
   turns and lane changes from every speed are covered.
3. k-means (k-means++ seeds, Lloyd steps) on the 0.5 s view with the heading scaled to metres; each entry
   is the mean of its members in the full 40-step space (`kmeans.py` says why it is not scipy's kmeans2).

Saving and loading (vocabulary.npy + JSON sidecar): `vocabulary_file.py`; coverage of held-out human
driving (min-ADE / min-FDE): `coverage.py`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flowr2a.config_utils import from_dict
from flowr2a.data.kmeans import kmeans, member_means
from flowr2a.sim.motion_primitives import motion_primitives
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log

NUM_POSES = 40  # 0.1 ... 4.0 s
DT = 0.1
HORIZON = NUM_POSES * DT
VIEW = slice(4, None, 5)  # the 8 poses at 0.5 ... 4.0 s (GTRS: indices 5k - 1)
SIZE_RANGE = (256, 8192)
RESERVED_SPLITS = ("train", "val", "test")  # the dataset's splits: the vocabulary must not see them
PATH_GRID = 200  # arclength samples per perturbed path: < 0.5 m apart for paths up to 100 m
PROFILE_SUBSTEPS = 10  # integration substeps per 0.1 s of an acceleration profile
CHUNK_ROWS = 8192  # perturbed trajectories built at once (bounds memory: ~PATH_GRID * 3 floats each)


@dataclass(frozen=True)
class VocabConfig:
    size: int = 1024  # V
    seed: int = 0  # source logs, perturbations and k-means initialisation
    # ---- source: human futures of generated logs of a split of the vocabulary's own
    source_split: str = "vocab"
    source_logs: int = 16
    frames_per_log: int = 16  # per source log, 0.5 s apart: simulating the log is the cost, not a frame
    # ---- perturbed copies of each human trajectory
    perturbations_per_trajectory: int = 64
    accel_probability: float = 0.4  # share of copies with a constant-acceleration profile (else scaled)
    speed_scale: tuple[float, float] = (0.3, 1.6)  # factor on the logged progress along the path
    accel: tuple[float, float] = (-6.0, 3.0)  # m/s^2 from the logged speed; speed clipped to [0, max_speed]
    max_speed: float = 20.0  # m/s no scaled-up or accelerating copy exceeds (unless the log already does)
    yaw_rate_probability: float = 0.4  # share of copies whose path is bent
    yaw_rate: tuple[float, float] = (-0.1, 0.1)  # rad/s added at the copy's mean speed
    max_curvature_change: float = 0.2  # 1/m: caps the bend of slow copies
    lateral_probability: float = 0.3  # share of copies with a lateral ramp
    lateral_offset: tuple[float, float] = (0.5, 3.5)  # m, either side
    lateral_duration: tuple[float, float] = (2.5, 5.0)  # s of travel at the copy's mean speed
    lateral_min_length: float = 12.0  # m: the shortest ramp (slow copies), curvature <= D pi^2 / (2 L^2)
    lateral_start: tuple[float, float] = (0.0, 0.5)  # where the ramp starts, as a share of the path
    # ---- generic motion primitives (flowr2a.sim.motion_primitives) at logged speeds
    primitive_speeds: int = 16
    primitives_per_speed: int = 48
    primitive_max_heading: float = 1.8  # rad: tighter spins (u-turns at walking pace) are dropped
    # ---- clustering
    kmeans_iterations: int = 30
    heading_weight: float = 1.0  # m per rad: the heading's weight in the clustering distance
    # ---- coverage report: human futures of held-out logs of the user's world
    holdout_split: str = "vocab_holdout"
    holdout_logs: int = 50

    def __post_init__(self):
        lo, hi = SIZE_RANGE
        if not (isinstance(self.size, int) and lo <= self.size <= hi):
            raise ValueError(f"vocab.size={self.size!r} must be an integer in {lo} .. {hi}")
        for name in ("source_split", "holdout_split"):
            if getattr(self, name) in RESERVED_SPLITS:
                raise ValueError(
                    f"vocab.{name}={getattr(self, name)!r} is a dataset split; use a split name of the "
                    f"vocabulary's own (not one of {list(RESERVED_SPLITS)})"
                )
        if self.source_split == self.holdout_split:
            raise ValueError(f"vocab.holdout_split={self.holdout_split!r} must differ from source_split")
        for name in ("source_logs", "frames_per_log", "kmeans_iterations", "holdout_logs"):
            if getattr(self, name) < 1:
                raise ValueError(f"vocab.{name}={getattr(self, name)} must be >= 1")
        for name in ("perturbations_per_trajectory", "primitive_speeds", "primitives_per_speed"):
            if getattr(self, name) < 0:
                raise ValueError(f"vocab.{name}={getattr(self, name)} must be >= 0")
        for name in ("accel_probability", "yaw_rate_probability", "lateral_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"vocab.{name}={getattr(self, name)} must be in [0, 1]")
        for name in ("speed_scale", "lateral_offset", "lateral_duration"):
            if min(getattr(self, name)) < 0:
                raise ValueError(f"vocab.{name}={list(getattr(self, name))} must be >= 0")
        if not 0.0 <= min(self.lateral_start) <= max(self.lateral_start) <= 1.0:
            raise ValueError(f"vocab.lateral_start={list(self.lateral_start)} must lie in [0, 1]")
        for name in (
            "max_speed",
            "max_curvature_change",
            "lateral_min_length",
            "heading_weight",
            "primitive_max_heading",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"vocab.{name}={getattr(self, name)} must be > 0")

    @classmethod
    def from_dict(cls, data: dict | None) -> VocabConfig:
        """Build from a plain (Hydra) mapping; unknown keys and empty ranges are errors that name them."""
        return from_dict(cls, data, "vocab")


# ============================================================================================= 1. source
def source_world(world_cfg: WorldConfig, cfg: VocabConfig) -> WorldConfig:
    """The user's world with the vocabulary's number of frames per log."""
    return dataclasses.replace(
        world_cfg, log=dataclasses.replace(world_cfg.log, frames_per_log=cfg.frames_per_log)
    )


def human_futures(
    world_cfg: WorldConfig,
    seed: int,
    split: str,
    num_logs: int,
    on_log: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(M, 40, 3) logged ego futures of every frame of `num_logs` logs and (M,) the ego speeds at t0."""
    futures, speeds = [], []
    for log_index in range(num_logs):
        scenes = generate_log(world_cfg, seed, split, log_index)
        futures += [s.human_future for s in scenes]
        speeds += [float(s.ego_state[3]) for s in scenes]
        if on_log is not None:
            on_log(len(scenes))
    return np.asarray(futures, dtype=np.float64), np.asarray(speeds, dtype=np.float64)


def held_out_trajectories(
    world_cfg: WorldConfig, cfg: VocabConfig, on_log: Callable[[int], None] | None = None
) -> np.ndarray:
    """(H, 40, 3) human futures of the user's world (its own frames per log) on the held-out split."""
    return human_futures(world_cfg, cfg.seed, cfg.holdout_split, cfg.holdout_logs, on_log)[0]


# ======================================================================================= 2. perturbations
def _interp_rows(query: np.ndarray, knots: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Row-wise linear interpolation: query (R, Q) in non-decreasing knots (R, K), values (R, K, C) -> (R, Q, C).
    Queries are clamped to each row's knot range; repeated knots (a standstill) take the first value."""
    r, k = knots.shape
    span = max(float(knots.max()), float(query.max()), 0.0) + 1.0
    offset = span * np.arange(r)[:, None]  # (R, 1): rows on disjoint stretches of one sorted axis
    q = np.clip(query, knots[:, :1], knots[:, -1:])  # (R, Q)
    flat = np.searchsorted((knots + offset).ravel(), (q + offset).ravel(), side="right") - 1
    i = np.clip(flat.reshape(q.shape) - k * np.arange(r)[:, None], 0, k - 2)  # (R, Q) left knot
    left = np.take_along_axis(knots, i, axis=1)
    width = np.take_along_axis(knots, i + 1, axis=1) - left
    w = np.clip(np.divide(q - left, width, out=np.zeros_like(q), where=width > 0), 0.0, 1.0)[..., None]
    rows = np.arange(r)[:, None]
    return (1.0 - w) * values[rows, i] + w * values[rows, i + 1]  # (R, Q, C)


def _cumulative_trapezoid(f: np.ndarray, step: np.ndarray) -> np.ndarray:
    """f (R, G, C) on uniform grids of spacing step (R,) -> (R, G, C) integrals from the first sample."""
    inner = 0.5 * (f[:, 1:] + f[:, :-1]) * step[:, None, None]
    return np.concatenate([np.zeros_like(f[:, :1]), np.cumsum(inner, axis=1)], axis=1)


def _progress(
    knot_s: np.ndarray, speed: np.ndarray, cfg: VocabConfig, params: dict[str, np.ndarray]
) -> np.ndarray:
    """(R, 40) arclength reached at t = 0.1 ... 4.0 s: the logged progress scaled, or a constant-acceleration
    profile from the logged speed (never reversing, so braking ends in a stop)."""
    peak = np.diff(knot_s, axis=1).max(axis=1) / DT  # (R,) the logged top speed
    # Scaling up stops at max_speed (a fast log scaled by 1.6 would run at 35 m/s); scaling down is free.
    scale = np.minimum(params["scale"], np.maximum(1.0, cfg.max_speed / np.maximum(peak, 1e-6)))  # (R,)
    scaled = scale[:, None] * knot_s[:, 1:]  # (R, 40)
    dt = DT / PROFILE_SUBSTEPS
    t = dt * np.arange(NUM_POSES * PROFILE_SUBSTEPS + 1)  # (T,) 0 ... 4 s
    cap = np.maximum(cfg.max_speed, speed)[:, None]  # (R, 1)
    v = np.clip(speed[:, None] + params["accel"][:, None] * t, 0.0, cap)  # (R, T)
    s = np.concatenate([np.zeros((len(v), 1)), np.cumsum(0.5 * (v[:, 1:] + v[:, :-1]) * dt, axis=1)], axis=1)
    accelerated = s[:, PROFILE_SUBSTEPS::PROFILE_SUBSTEPS]  # (R, 40)
    return np.where(params["use_accel"][:, None], accelerated, scaled)


def _path_on_grid(knots: np.ndarray, knot_s: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The logged path at arclengths grid (R, G): xy (R, G, 2) and unwrapped heading (R, G). Past the logged
    end the path goes straight on along the final heading."""
    end_s = knot_s[:, -1:]  # (R, 1)
    on_path = _interp_rows(grid, knot_s, knots)  # (R, G, 3), clamped at the end
    beyond = np.maximum(grid - end_s, 0.0)  # (R, G)
    end_heading = knots[:, -1, 2][:, None]  # (R, 1)
    xy = on_path[..., :2] + beyond[..., None] * np.stack([np.cos(end_heading), np.sin(end_heading)], axis=-1)
    return xy, on_path[..., 2]


def _bend(
    xy: np.ndarray, heading: np.ndarray, grid: np.ndarray, curvature: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Add a constant curvature (R,) to the path: heading grows by curvature * s and the positions follow
    it (the integral of the heading change is added, so the logged shape is kept where curvature = 0)."""
    bent = heading + curvature[:, None] * grid  # (R, G)
    delta = np.stack([np.cos(bent) - np.cos(heading), np.sin(bent) - np.sin(heading)], axis=-1)  # (R, G, 2)
    return xy + _cumulative_trapezoid(delta, grid[:, 1] - grid[:, 0]), bent


def _shift(
    xy: np.ndarray, heading: np.ndarray, grid: np.ndarray, params: dict[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Offset the path sideways by a smooth ramp d(s) = D (1 - cos(pi u)) / 2, u = (s - start) / length.

    The offset curve of a path of curvature k has the tangent angle heading + atan2(d', 1 - k d), so the
    heading stays tangent to the motion; offsets depend on arclength, so there is no sideways creep at a stop.
    """
    length = params["lateral_length"][:, None]  # (R, 1)
    u = np.clip((grid - params["lateral_start"][:, None]) / length, 0.0, 1.0)  # (R, G)
    d = params["lateral_offset"][:, None] * 0.5 * (1.0 - np.cos(np.pi * u))  # (R, G)
    dd = params["lateral_offset"][:, None] * np.pi / (2.0 * length) * np.sin(np.pi * u)  # (R, G) dd/ds
    curvature = np.gradient(heading, axis=1) / np.maximum(grid[:, 1:2] - grid[:, :1], 1e-9)  # (R, G)
    normal = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)  # (R, G, 2) to the left
    # 1 - k d > 0 unless the offset exceeds the turn radius; the floor keeps such rare cases finite.
    return xy + d[..., None] * normal, heading + np.arctan2(dd, np.maximum(1.0 - curvature * d, 0.2))


def _sample(grid: np.ndarray, xy: np.ndarray, heading: np.ndarray, progress: np.ndarray) -> np.ndarray:
    """Poses (R, 40, 3) at arclengths progress (R, 40) on the uniform grids (R, G)."""
    step = np.maximum(grid[:, 1] - grid[:, 0], 1e-12)[:, None]  # (R, 1)
    position = progress / step  # (R, 40) in grid units
    i = np.clip(np.floor(position).astype(int), 0, grid.shape[1] - 2)
    w = np.clip(position - i, 0.0, 1.0)
    rows = np.arange(len(grid))[:, None]
    values = np.concatenate([xy, heading[..., None]], axis=-1)  # (R, G, 3)
    poses = (1.0 - w[..., None]) * values[rows, i] + w[..., None] * values[rows, i + 1]  # (R, 40, 3)
    poses[..., 2] = np.angle(np.exp(1j * poses[..., 2]))  # wrap to (-pi, pi]
    return poses


def _draw_params(num: int, cfg: VocabConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Every random choice of `num` perturbed copies, drawn up front so that chunking changes nothing."""
    side = np.where(rng.random(num) < 0.5, -1.0, 1.0)
    return {
        "use_accel": rng.random(num) < cfg.accel_probability,
        "scale": rng.uniform(*cfg.speed_scale, num),
        "accel": rng.uniform(*cfg.accel, num),
        "use_bend": rng.random(num) < cfg.yaw_rate_probability,
        "yaw_rate": rng.uniform(*cfg.yaw_rate, num),
        "use_lateral": rng.random(num) < cfg.lateral_probability,
        "lateral_offset": side * rng.uniform(*cfg.lateral_offset, num),
        "lateral_duration": rng.uniform(*cfg.lateral_duration, num),
        "lateral_start_share": rng.uniform(*cfg.lateral_start, num),
    }


def perturb(humans: np.ndarray, speeds: np.ndarray, cfg: VocabConfig, rng: np.random.Generator) -> np.ndarray:
    """(M, 40, 3) human futures and (M,) their t0 speeds -> (M * P, 40, 3) perturbed copies, P per human."""
    copies = cfg.perturbations_per_trajectory
    source = np.repeat(np.arange(len(humans)), copies)  # (R,) the human each copy comes from
    params = _draw_params(len(source), cfg, rng)
    knots = np.concatenate([np.zeros((len(humans), 1, 3)), humans], axis=1)  # (M, 41, 3) from t0
    knots[..., 2] = np.unwrap(knots[..., 2], axis=1)
    knot_s = np.concatenate(
        [
            np.zeros((len(humans), 1)),
            np.cumsum(np.linalg.norm(np.diff(knots[..., :2], axis=1), axis=-1), axis=1),
        ],
        axis=1,
    )  # (M, 41) arclength at t = 0 ... 4 s
    out = np.empty((len(source), NUM_POSES, 3))
    for start in range(0, len(source), CHUNK_ROWS):
        rows = slice(start, start + CHUNK_ROWS)
        out[rows] = _perturb_chunk(
            knots[source[rows]], knot_s[source[rows]], speeds[source[rows]], cfg, params, rows
        )
    return out


def _perturb_chunk(knots, knot_s, speed, cfg: VocabConfig, all_params: dict, rows: slice) -> np.ndarray:
    params = {k: v[rows] for k, v in all_params.items()}
    progress = _progress(knot_s, speed, cfg, params)  # (R, 40)
    reach = np.maximum(progress[:, -1], 1e-6)  # (R,) the copy's path length
    grid = reach[:, None] * np.linspace(0.0, 1.0, PATH_GRID)  # (R, G)
    xy, heading = _path_on_grid(knots, knot_s, grid)
    mean_speed = reach / HORIZON  # (R,)
    # A yaw-rate change at the mean speed as a curvature, so that the heading turns with distance, not time.
    bias = np.clip(
        params["yaw_rate"] / np.maximum(mean_speed, 1e-6), -cfg.max_curvature_change, cfg.max_curvature_change
    )
    curvature = np.where(params["use_bend"], bias, 0.0)  # (R,)
    xy, heading = _bend(xy, heading, grid, curvature)
    params["lateral_offset"] = np.where(params["use_lateral"], params["lateral_offset"], 0.0)
    params["lateral_length"] = np.maximum(mean_speed * params["lateral_duration"], cfg.lateral_min_length)
    params["lateral_start"] = params["lateral_start_share"] * reach
    xy, heading = _shift(xy, heading, grid, params)
    return _sample(grid, xy, heading, progress)


def primitives(speeds: np.ndarray, cfg: VocabConfig, rng: np.random.Generator) -> np.ndarray:
    """(P, 40, 3) generic primitives from `primitive_speeds` speeds drawn among the logged ones, without those
    that turn by more than `primitive_max_heading` (the primitives' curvature range is the same at any speed)."""
    if cfg.primitive_speeds == 0 or cfg.primitives_per_speed == 0:
        return np.zeros((0, NUM_POSES, 3))
    chosen = rng.choice(speeds, cfg.primitive_speeds)
    seeds = rng.integers(0, 2**31, cfg.primitive_speeds)
    out = np.concatenate(
        [motion_primitives(v, cfg.primitives_per_speed, int(s)) for v, s in zip(chosen, seeds)], axis=0
    )  # (S * per_speed, 40, 3)
    return out[np.abs(out[..., 2]).max(axis=1) <= cfg.primitive_max_heading]


def gather_trajectories(
    world_cfg: WorldConfig, cfg: VocabConfig, on_log: Callable[[int], None] | None = None
) -> np.ndarray:
    """(N, 40, 3) float64: the human futures of the source logs, their perturbed copies and the primitives.
    `on_log(num_trajectories)` is called after each source log (a progress bar)."""
    humans, speeds = human_futures(
        source_world(world_cfg, cfg), cfg.seed, cfg.source_split, cfg.source_logs, on_log
    )
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(2)[0])
    return np.concatenate([humans, perturb(humans, speeds, cfg, rng), primitives(speeds, cfg, rng)], axis=0)


# ========================================================================================== 3. clustering
def features(trajectories: np.ndarray, heading_weight: float) -> np.ndarray:
    """(N, 40, 3) -> (N, 24) float32 clustering features: the 0.5 s view with the heading in metres."""
    view = trajectories[:, VIEW] * np.array([1.0, 1.0, heading_weight])  # (N, 8, 3)
    return np.ascontiguousarray(view.reshape(len(view), -1), dtype=np.float32)


def cluster(trajectories: np.ndarray, cfg: VocabConfig) -> np.ndarray:
    """(N, 40, 3) -> (V, 40, 3) float32 k-means vocabulary, V = cfg.size (kmeans() itself takes any k)."""
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(2)[1])
    labels = kmeans(features(trajectories, cfg.heading_weight), cfg.size, cfg.kmeans_iterations, rng)
    return member_means(trajectories, labels, cfg.size)


def build_vocabulary(
    world_cfg: WorldConfig, cfg: VocabConfig, on_log: Callable[[int], None] | None = None
) -> np.ndarray:
    """(V, 40, 3) float32 vocabulary; deterministic in (world_cfg, cfg)."""
    return cluster(gather_trajectories(world_cfg, cfg, on_log), cfg)


def gtrs_view(vocab: np.ndarray) -> np.ndarray:
    """(V, 40, 3) -> (V, 8, 3): the poses at 0.5 ... 4.0 s (indices 4, 9, ..., 39), as GTRS compares them."""
    if vocab.ndim != 3 or vocab.shape[1:] != (NUM_POSES, 3):
        raise ValueError(f"a vocabulary has shape (V, {NUM_POSES}, 3); got {vocab.shape}")
    return vocab[:, VIEW]
