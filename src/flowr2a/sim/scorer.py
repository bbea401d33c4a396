"""The batched NAVSIM-compatible scorer: one call simulates and scores P trajectories of one scene.

    result = score(scene, trajectories)            # trajectories: (P, 8, 3) or (P, 40, 3), ego frame
    result.epdms, result.ttc_time, result.ego_area  # (P,), (P, 40), (P, 8, 2)

The reference plan (scene.reference_trajectory) is simulated with them and normalises EP; the human's
logged future is simulated in the same batch and scored as if alone for the human penalty filter.
Everything is numpy, vectorised over P; nothing is cached between calls (a first call on an unseen scene
costs what any call costs: the map is indexed over the extent of the call's own points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.sim import aggregate
from flowr2a.sim.centerline import Centerline
from flowr2a.sim.collisions import (
    Tracks,
    find_contacts,
    no_at_fault_collisions,
    ttc_candidates,
    ttc_violations,
)
from flowr2a.sim.comfort import comfort_checks, extended_comfort, history_comfort
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.geometry import ego_points
from flowr2a.sim.interpolation import reference_poses, validate_poses
from flowr2a.sim.map_queries import SceneMap, ego_areas
from flowr2a.sim.result import ScoreResult
from flowr2a.sim.simulate import simulate
from flowr2a.sim.traffic_light_compliance import red_light_violations
from flowr2a.world.scene import Scene

# The map index covers the box of the points a call scores, but never more than this around the ego
# (points beyond it take a slow exact path); its cells are MAP_CELL wide. Both change speed, not results.
MAP_RADIUS = 110.0  # m
MAP_CELL = 0.25  # m: 2x faster queries than 0.5 m for a barely slower build (measured at P = 92 and 1025)


def required_steps(config: ScorerConfig) -> int:
    """Object steps a scene must hold: 41 states plus the longest TTC projection."""
    return config.tracker.num_steps + 1 + max(config.ttc_offsets + config.ttc_time_offsets)


@dataclass
class SceneContext:
    """What scoring needs of a scene besides the map: built per call from the scene alone (a few hundred
    microseconds, so nothing per scene is cached between calls)."""

    centerline: Centerline
    tracks: Tracks
    tracks_v1: Tracks | None  # v1 keeps tracks that touch the ego at t0; None when none does


def scene_context(scene: Scene, config: ScorerConfig) -> SceneContext:
    if not np.isfinite(scene.ego_state).all():
        raise ValueError(f"scene {scene.token} has a NaN or infinite ego state {scene.ego_state}")
    if scene.num_steps < required_steps(config):
        raise ValueError(
            f"scene {scene.token} has {scene.num_steps} object steps; at least {required_steps(config)} are "
            f"needed (41 states + the {max(config.ttc_offsets + config.ttc_time_offsets)}-step TTC projection)"
        )
    if len(scene.road_map.route_centerline) < 2:
        raise ValueError(
            f"scene {scene.token} has no route (its route centerline has "
            f"{len(scene.road_map.route_centerline)} points)"
        )
    if config.lane_keeping_deviation <= 0:
        raise ValueError(f"lane_keeping_deviation={config.lane_keeping_deviation} must be > 0 m")
    tracks = Tracks.from_scene(scene, scene.ego_state, config)
    tracks_v1 = (
        Tracks.from_scene(scene, scene.ego_state, config, remove_t0_overlap=False)
        if tracks.removed.any()
        else None
    )
    return SceneContext(Centerline(scene.road_map.route_centerline), tracks, tracks_v1)


def map_for_points(scene: Scene, points: np.ndarray) -> SceneMap:
    """The scene map indexed over the box of `points` (..., 2), clipped to MAP_RADIUS around the ego."""
    x, y = points[..., 0], points[..., 1]  # per component: numpy's axis-0 min of (N, 2) is 30x slower
    ego = scene.ego_state[:2]
    lo = np.maximum([x.min(), y.min()], ego - MAP_RADIUS)
    hi = np.minimum([x.max(), y.max()], ego + MAP_RADIUS) + MAP_CELL  # the top edge inside the last cell
    return SceneMap.build(scene.road_map, lo, np.maximum(hi, lo + MAP_CELL), MAP_CELL)


def evaluate_states(scene: Scene, states: np.ndarray, config: ScorerConfig, context: SceneContext) -> dict:
    """Every per-trajectory quantity before EP normalisation, for simulated states (N, 41, 11)."""
    n, t_count = states.shape[:2]
    pts = ego_points(states, config.vehicle)
    scene_map = map_for_points(scene, pts["all"])
    areas = ego_areas(scene_map, pts["all"])
    tracks = context.tracks
    offsets = sorted(set(config.ttc_offsets) | set(config.ttc_time_offsets))
    contacts = find_contacts(states, pts["centre"], pts["forward"], tracks, offsets, config)
    nc, collision_step = no_at_fault_collisions(contacts, states, pts, areas, tracks, config)
    last, k = t_count - 1, len(tracks.stopped)
    candidates = ttc_candidates(contacts, states, pts, areas, tracks, config)  # shared by both TTC rules
    ttc_pass = ttc_violations(candidates, config.ttc_offsets, 0, last, n, k)
    v2_limit = last - max(config.ttc_offsets)
    in_v2 = ttc_pass.step <= v2_limit
    nc_v1, ttc_v1_pass = nc, ttc_pass
    if context.tracks_v1 is not None:
        tracks_v1 = context.tracks_v1
        contacts_v1 = find_contacts(states, pts["centre"], pts["forward"], tracks_v1, offsets, config)
        nc_v1, _ = no_at_fault_collisions(contacts_v1, states, pts, areas, tracks_v1, config)
        candidates_v1 = ttc_candidates(contacts_v1, states, pts, areas, tracks_v1, config)
        ttc_v1_pass = ttc_violations(candidates_v1, config.ttc_offsets, 0, last, n, k)
    ttc_v1 = np.ones(n)
    ttc_v1[ttc_v1_pass.traj] = 0.0
    ttc = np.ones(n)
    ttc[ttc_pass.traj[in_v2]] = 0.0
    first_ttc = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first_ttc, ttc_pass.traj[in_v2], ttc_pass.step[in_v2])

    time_pass = ttc_violations(candidates, config.ttc_time_offsets, 1, last, n, k)
    dt = config.tracker.dt
    ttc_time = np.full((n, t_count - 1), config.ttc_time_horizon)
    np.minimum.at(ttc_time, (time_pass.traj, time_pass.step - 1), time_pass.offset * dt)

    centre = pts["centre"]
    step_length = np.zeros((n, t_count))
    step_x, step_y = np.diff(centre[..., 0], axis=1), np.diff(centre[..., 1], axis=1)  # (N, T - 1)
    step_length[:, 1:] = np.sqrt(step_x * step_x + step_y * step_y)
    window = int(round(config.ddc_horizon / dt))

    def direction_compliance(mask):
        oncoming = np.where(mask, step_length, 0.0)
        cumulative = np.concatenate([np.zeros((n, 1)), np.cumsum(oncoming, axis=1)], axis=1)
        upper = np.arange(1, t_count + 1)
        lower = np.maximum(0, upper - window - 1)
        worst = (cumulative[:, upper] - cumulative[:, lower]).max(axis=1)
        return np.where(
            worst < config.ddc_compliance_threshold,
            1.0,
            np.where(worst < config.ddc_violation_threshold, 0.5, 0.0),
        )

    centerline = context.centerline
    _, start_arc = centerline.nearest(centre[:1, 0])  # every plan starts from the same state
    _, end_arc = centerline.nearest(centre[:, -1])
    off_lane = centerline.farther_than(centre.reshape(-1, 2), config.lane_keeping_deviation).reshape(
        n, t_count
    )
    return {
        "nc": nc,
        "nc_v1": nc_v1,
        "collision_step": collision_step,
        "dac": np.where(areas.non_drivable.any(axis=1), 0.0, 1.0),
        "ddc": direction_compliance(areas.oncoming & ~areas.centre_in_intersection),
        "ddc_v1": direction_compliance(areas.oncoming),
        "tlc": np.where(red_light_violations(scene, scene_map, pts["corners"], areas).any(axis=1), 0.0, 1.0),
        "ttc": ttc,
        "ttc_v1": ttc_v1,
        "ttc_step": np.where(first_ttc == np.iinfo(np.int64).max, -1, first_ttc),
        "ttc_time": ttc_time,
        "progress": np.maximum(0.0, end_arc - start_arc[0]),
        "lk": lane_keeping(off_lane, areas.centre_in_intersection, config),
        "c": comfort_checks(
            states, config.comfort, config.vehicle.rear_axle_to_center, v1=True, dt=dt
        ).astype(float),
        "ego_area": np.stack([areas.non_drivable, areas.oncoming], axis=-1)[:, 5::5],
    }


def lane_keeping(off_lane: np.ndarray, in_intersection: np.ndarray, config: ScorerConfig) -> np.ndarray:
    """(N,) 0 once 20 consecutive non-intersection steps are > 0.5 m off the centerline (N, T)."""
    limit = int(np.ceil(config.lane_keeping_horizon / config.tracker.dt))
    counter = np.zeros(len(off_lane), dtype=int)
    failed = np.zeros(len(off_lane), dtype=bool)
    for t in range(off_lane.shape[1]):
        skip = in_intersection[:, t]
        deviates = off_lane[:, t]
        counter = np.where(skip, counter, np.where(deviates, counter + 1, 0))
        failed |= counter >= limit
    return np.where(failed, 0.0, 1.0)


def _human_alone(m_human: dict, config: ScorerConfig) -> dict:
    """The human filter's run (NAVSIM scores the logged trajectory in a batch of its own, with no history,
    so HC = 1 and EP is normalised by its own progress) from its per-trajectory quantities."""
    m = dict(m_human)
    m["hc"] = np.ones(1)
    m["ep"] = aggregate.normalise_progress(
        m["progress"], m["nc"] * m["dac"] * m["ddc"] * m["tlc"], config.progress_distance_threshold, v1=False
    )
    return m


def score(
    scene: Scene,
    trajectories: np.ndarray,
    config: ScorerConfig | None = None,
    previous_states: np.ndarray | None = None,
) -> ScoreResult:
    """Simulate and score (P, 8|40, 3) ego-frame trajectories; `previous_states` (P, 41, 11) enables EC."""
    return score_sets(scene, [trajectories], config, [previous_states])[0]


def score_sets(
    scene: Scene,
    sets: list[np.ndarray],
    config: ScorerConfig | None = None,
    previous_states: list[np.ndarray | None] | None = None,
) -> list[ScoreResult]:
    """Several trajectory sets of one scene, each scored exactly as its own `score` call would score it (EP
    normalised over that set, ep_safe's maximum within it), all simulated and checked in one batch."""
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a flowr2a.world.scene.Scene; got {type(scene).__name__}")
    config = config or ScorerConfig()
    sets = [validate_poses(t) for t in sets]
    previous_states = [None] * len(sets) if previous_states is None else list(previous_states)
    if len(previous_states) != len(sets):
        raise ValueError(
            f"previous_states has {len(previous_states)} entries for {len(sets)} sets: one per set (or None)"
        )
    if scene.reference_trajectory is None:
        raise ValueError(
            f"scene {scene.token} has no reference plan (EP's normaliser): score planned scenes "
            "(flowr2a.sim.reference_planner.planned_log), as labeling does"
        )
    previous_states = [_checked_previous(p, len(t)) for p, t in zip(previous_states, sets)]
    context = scene_context(scene, config)
    # One batch: the reference plan (EP's normaliser), the human's 8 logged poses (the human filter; NAVSIM
    # uses get_future_trajectory(8)) and the sets. Every per-trajectory quantity is independent of the batch,
    # so simulating them together gives each one's own states and sub-scores.
    extra = [scene.human_poses[None]] if config.human_filter else []
    plans = np.concatenate(
        [
            scene.reference_trajectory[None],
            *[_as_40_knots(p) for p in extra],
            *[_as_40_knots(t) for t in sets],
        ]
    )
    states_all = simulate(scene.ego_state, plans, config)
    m_all = evaluate_states(scene, states_all, config, context)
    ref = {k: v[0] for k, v in m_all.items()}
    human = _human_alone({k: v[1:2] for k, v in m_all.items()}, config) if config.human_filter else None
    bounds = np.cumsum([1 + len(extra), *(len(t) for t in sets)])
    return [
        _set_result(
            scene, {k: v[a:b] for k, v in m_all.items()}, states_all[a:b], ref, human, previous, config
        )
        for a, b, previous in zip(bounds[:-1], bounds[1:], previous_states)
    ]


def _checked_previous(previous_states: np.ndarray | None, count: int) -> np.ndarray | None:
    if previous_states is None:
        return None
    previous_states = np.asarray(previous_states, dtype=np.float64)
    if not np.isfinite(previous_states).all():
        raise ValueError("previous_states contains NaN or infinite values")
    if previous_states.shape != (count, 41, 11):
        raise ValueError(f"previous_states must be {(count, 41, 11)}; got {previous_states.shape}")
    return previous_states


def _set_result(
    scene, m: dict, states, ref: dict, human: dict | None, previous_states, config
) -> ScoreResult:
    """One set's scores from its per-trajectory quantities: comfort over the history, EP against the
    reference plan (pairwise, or over the set), the aggregates and the human filter."""
    m["hc"] = history_comfort(states, scene.ego_history, config).astype(float)
    m["ec"] = (
        extended_comfort(states, previous_states, config).astype(float)
        if previous_states is not None
        else np.full(len(states), np.nan)
    )
    gate_v2 = m["nc"] * m["dac"] * m["ddc"] * m["tlc"]
    gate_v1 = m["nc_v1"] * m["dac"]
    m["ep"] = aggregate.ego_progress(
        m["progress"],
        gate_v2,
        ref["progress"],
        ref["nc"] * ref["dac"] * ref["ddc"] * ref["tlc"],
        config,
        v1=False,
    )
    m["ep_v1"] = aggregate.ego_progress(
        m["progress"], gate_v1, ref["progress"], ref["nc_v1"] * ref["dac"], config, v1=True
    )
    m["ep_safe"] = aggregate.safety_masked_progress(m["ep"], m["nc"], m["ttc"])
    m["pdms"] = aggregate.pdms(m, config)
    m["pdm_score"] = aggregate.epdms(m, config, with_ec=False)
    filtered = aggregate.human_filtered(m, human) if human is not None else m
    m["epdms"] = aggregate.epdms(filtered, config)
    return ScoreResult(states=states, **m)


def _as_40_knots(poses: np.ndarray) -> np.ndarray:
    """8-pose plans -> the 40 knots the simulator's linear interpolation makes of them (same states), so
    that they share one batch with the 40-pose reference plan."""
    if poses.shape[1] == 40:
        return poses
    return reference_poses(np.zeros(3), poses)[:, 1:]  # the ego frame is the global frame at the origin
