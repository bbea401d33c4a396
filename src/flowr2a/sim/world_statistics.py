"""Does the world make FlowR2A's question meaningful? Statistics over generated scenes.

For every scene a generic trajectory set (motion primitives from the ego's speed) is scored, and we
measure: how often each hard constraint fails and at which step it starts to; how many distinct good
actions a scene admits (multimodality); whether more progress brings a trajectory closer to a hard
constraint; and how a constant-velocity plan compares with the logged human (NAVSIM's filter criterion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage

from flowr2a.sim.result import HARD_CONSTRAINTS, ScoreResult
from flowr2a.world.geometry import Path
from flowr2a.world.scene import Scene


@dataclass(frozen=True)
class StatsConfig:
    good_threshold: float = 0.8  # EPDMS of a "good" action
    mode_distance: float = 4.0  # m between endpoints of two different good actions
    progress_bins: int = 5
    lane_width: float = 3.5  # m, to name the lane of an endpoint relative to the route
    stopped_speed: float = 1.0  # m/s at 4 s below which an action "stops"


def constant_velocity_plan(scene: Scene) -> np.ndarray:
    """(40, 3) NAVSIM's constant-velocity agent: current speed, straight along the current heading."""
    speed = float(np.hypot(scene.ego_state[3], scene.ego_state[4]))
    t = np.arange(1, 41) * 0.1
    return np.stack([speed * t, np.zeros(40), np.zeros(40)], axis=-1)


def first_violation_steps(r: ScoreResult) -> dict[str, np.ndarray]:
    """Simulation step (0..40) at which NC, TTC and DAC first fail; -1 where they do not."""
    off_road = r.ego_area[:, :, 0]  # at steps 5, 10, ..., 40
    dac_step = np.where(off_road.any(1), 5 * (off_road.argmax(1) + 1), -1)
    return {"nc": r.collision_step.astype(int), "ttc": r.ttc_step.astype(int), "dac": dac_step}


def count_modes(trajectories: np.ndarray, epdms: np.ndarray, cfg: StatsConfig) -> int:
    """Clusters (single linkage, `mode_distance`) of the 4 s endpoints of good trajectories."""
    good = trajectories[epdms >= cfg.good_threshold, -1, :2]
    if len(good) < 2:
        return len(good)
    return int(fcluster(linkage(good, method="single"), t=cfg.mode_distance, criterion="distance").max())


def maneuver_classes(scene: Scene, trajectories: np.ndarray, epdms: np.ndarray, cfg: StatsConfig) -> int:
    """Distinct kinds of good action: (lane relative to the route at 4 s) x (stopped or moving at 4 s).

    Endpoint clusters chain a continuum of speeds into one mode; these classes instead separate the
    choices a planner must make -- keep the lane or change it, go or stop (e.g. yield or pass).
    """
    good = epdms >= cfg.good_threshold
    if not good.any():
        return 0
    end = scene.poses_to_global(trajectories[good, -1])
    _, lateral = Path(scene.road_map.route_centerline).project(end[:, :2])
    lane = np.round(lateral / cfg.lane_width).astype(int)
    moving = (
        np.linalg.norm(trajectories[good, -1, :2] - trajectories[good, -2, :2], axis=1) / 0.1
        > cfg.stopped_speed
    )
    return len(set(zip(lane.tolist(), moving.tolist())))


def scene_record(
    scene: Scene,
    trajectories: np.ndarray,
    generic: ScoreResult,
    human: ScoreResult,
    constant: ScoreResult,
    cfg: StatsConfig,
) -> dict:
    """One row of statistics for one scene."""
    steps = first_violation_steps(generic)
    progress_rank = np.argsort(np.argsort(generic.progress)) / max(1, len(generic.progress) - 1)
    hard_fail = np.zeros(len(generic.progress), dtype=bool)
    for name in HARD_CONSTRAINTS:
        hard_fail |= getattr(generic, name) < 1.0
    return {
        "token": scene.token,
        "scene_type": scene.scene_type,
        **{f"fail_{name}": float((getattr(generic, name) < 1.0).mean()) for name in HARD_CONSTRAINTS},
        "fail_any_hard": float(hard_fail.mean()),
        "steps": steps,
        "modes": count_modes(trajectories, generic.epdms, cfg),
        "maneuvers": maneuver_classes(scene, trajectories, generic.epdms, cfg),
        "good_share": float((generic.epdms >= cfg.good_threshold).mean()),
        "progress_rank": progress_rank,
        "hard_fail": hard_fail,
        **{f"human_fail_{name}": float(getattr(human, name)[0] < 1.0) for name in (*HARD_CONSTRAINTS, "lk")},
        "human_pdms": float(human.pdms[0]),
        "human_epdms": float(human.epdms[0]),
        "cv_pdms": float(constant.pdms[0]),
        "cv_epdms": float(constant.epdms[0]),
    }


def failure_by_progress(records: list[dict], bins: int) -> np.ndarray:
    """(bins,) share of trajectories failing a hard constraint per within-scene progress quantile."""
    rank = np.concatenate([r["progress_rank"] for r in records])
    fail = np.concatenate([r["hard_fail"] for r in records])
    which = np.minimum((rank * bins).astype(int), bins - 1)
    return np.array([fail[which == b].mean() for b in range(bins)])
