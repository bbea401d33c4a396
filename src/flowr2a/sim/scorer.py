"""The batched NAVSIM-compatible scorer: one call simulates and scores P trajectories of one scene.

    result = score(scene, trajectories)            # trajectories: (P, 8, 3) or (P, 40, 3), ego frame
    result.epdms, result.ttc_time, result.ego_area  # (P,), (P, 40), (P, 8, 2)

The reference plan (scene.reference_trajectory) is simulated with them and normalises EP; the human's
logged future is scored alone for the human penalty filter. Everything is numpy, vectorised over P.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from flowr2a.sim import aggregate
from flowr2a.sim.centerline import Centerline, DeviationGrid
from flowr2a.sim.collisions import Tracks, find_contacts, no_at_fault_collisions, ttc_violations
from flowr2a.sim.comfort import comfort_checks, extended_comfort, history_comfort
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.geometry import ego_points
from flowr2a.sim.interpolation import reference_poses, validate_poses
from flowr2a.sim.map_queries import SceneMap, ego_areas
from flowr2a.sim.result import ScoreResult
from flowr2a.sim.simulate import simulate
from flowr2a.sim.traffic_light_compliance import red_light_violations
from flowr2a.world.scene import Scene

MAP_RADIUS = 110.0  # m around the ego covered by the exact grid index (points beyond use a slow path)
MAP_CELL = 0.25  # m: smaller cells put fewer points on boundary cells (5x faster than 0.5)
_CACHE: OrderedDict = OrderedDict()  # per-scene map index, centerline and human scores


def content_digest(*arrays) -> str:
    """A digest of array contents (cache keys must not trust tokens or object ids)."""
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def clear_cache() -> None:
    _CACHE.clear()


def required_steps(config: ScorerConfig) -> int:
    """Object steps a scene must hold: 41 states plus the longest TTC projection."""
    return config.tracker.num_steps + 1 + max(config.ttc_offsets + config.ttc_time_offsets)


def _scene_context(scene: Scene, config: ScorerConfig) -> dict:
    """Map index and centerline of a scene (cached: labeling scores one scene in many calls)."""
    if not np.isfinite(scene.ego_state).all():
        raise ValueError(f"scene {scene.token} has a NaN or infinite ego state {scene.ego_state}")
    if scene.num_steps < required_steps(config):
        raise ValueError(
            f"scene {scene.token} has {scene.num_steps} object steps; at least {required_steps(config)} are "
            f"needed (41 states + the {max(config.ttc_offsets + config.ttc_time_offsets)}-step TTC projection)"
        )
    rm = scene.road_map
    key = (
        content_digest(
            rm.polygon_vertices,
            rm.polygon_offsets,
            rm.polygon_layers,
            rm.polygon_on_route,
            rm.route_centerline,
            scene.ego_state[:2],
        ),
        config.lane_keeping_deviation,
    )
    if key not in _CACHE:
        if len(scene.road_map.route_centerline) < 2:
            raise ValueError(
                f"scene {scene.token} has no route (its route centerline has "
                f"{len(scene.road_map.route_centerline)} points)"
            )
        centerline = Centerline(scene.road_map.route_centerline)
        _CACHE[key] = {
            "map": SceneMap.build(scene.road_map, scene.ego_state[:2], MAP_RADIUS, MAP_CELL),
            "centerline": centerline,
            "deviation": DeviationGrid(centerline, config.lane_keeping_deviation),
            "human": {},
        }
        while len(_CACHE) > 8:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    tracks = Tracks.from_scene(scene, scene.ego_state, config)
    # v1 keeps tracks that touch the ego at t0; only then does it need a track set of its own.
    tracks_v1 = (
        Tracks.from_scene(scene, scene.ego_state, config, remove_t0_overlap=False)
        if tracks.removed.any()
        else None
    )
    return {**_CACHE[key], "tracks": tracks, "tracks_v1": tracks_v1}


def evaluate_states(scene: Scene, states: np.ndarray, config: ScorerConfig, context: dict) -> dict:
    """Every per-trajectory quantity before EP normalisation, for simulated states (N, 41, 11)."""
    n, t_count = states.shape[:2]
    pts = ego_points(states, config.vehicle)
    areas = ego_areas(context["map"], pts["all"])
    tracks = context["tracks"]
    offsets = sorted(set(config.ttc_offsets) | set(config.ttc_time_offsets))
    contacts = find_contacts(states, pts["centre"], pts["forward"], tracks, offsets, config)
    nc, collision_step = no_at_fault_collisions(contacts, states, pts, areas, tracks, config)
    last = t_count - 1
    ttc_pass = ttc_violations(contacts, config.ttc_offsets, 0, last, states, pts, areas, tracks, config)
    v2_limit = last - max(config.ttc_offsets)
    in_v2 = ttc_pass.step <= v2_limit
    nc_v1, ttc_v1_pass = nc, ttc_pass
    if context["tracks_v1"] is not None:
        tracks_v1 = context["tracks_v1"]
        contacts_v1 = find_contacts(states, pts["centre"], pts["forward"], tracks_v1, offsets, config)
        nc_v1, _ = no_at_fault_collisions(contacts_v1, states, pts, areas, tracks_v1, config)
        ttc_v1_pass = ttc_violations(
            contacts_v1, config.ttc_offsets, 0, last, states, pts, areas, tracks_v1, config
        )
    ttc_v1 = np.ones(n)
    ttc_v1[ttc_v1_pass.traj] = 0.0
    ttc = np.ones(n)
    ttc[ttc_pass.traj[in_v2]] = 0.0
    first_ttc = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first_ttc, ttc_pass.traj[in_v2], ttc_pass.step[in_v2])

    time_pass = ttc_violations(contacts, config.ttc_time_offsets, 1, last, states, pts, areas, tracks, config)
    dt = config.tracker.dt
    ttc_time = np.full((n, t_count - 1), config.ttc_time_horizon)
    np.minimum.at(ttc_time, (time_pass.traj, time_pass.step - 1), time_pass.offset * dt)

    centre = pts["centre"]
    step_length = np.zeros((n, t_count))
    step_length[:, 1:] = np.linalg.norm(np.diff(centre, axis=1), axis=-1)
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

    centerline = context["centerline"]
    _, start_arc = centerline.nearest(centre[:1, 0])  # every plan starts from the same state
    _, end_arc = centerline.nearest(centre[:, -1])
    off_lane = context["deviation"].farther_than(centre.reshape(-1, 2)).reshape(n, t_count)
    return {
        "nc": nc,
        "nc_v1": nc_v1,
        "collision_step": collision_step,
        "dac": np.where(areas.non_drivable.any(axis=1), 0.0, 1.0),
        "ddc": direction_compliance(areas.oncoming & ~areas.centre_in_intersection),
        "ddc_v1": direction_compliance(areas.oncoming),
        "tlc": np.where(
            red_light_violations(scene, context["map"], pts["corners"], areas).any(axis=1), 0.0, 1.0
        ),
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


def _score_alone(scene: Scene, poses: np.ndarray, config: ScorerConfig, context: dict) -> dict:
    """The human filter's run: one trajectory in a batch of its own, no history (HC = 1)."""
    states = simulate(scene.ego_state, poses, config)
    m = evaluate_states(scene, states, config, context)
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
    config = config or ScorerConfig()
    trajectories = validate_poses(trajectories)
    if previous_states is not None:
        previous_states = np.asarray(previous_states, dtype=np.float64)
        if not np.isfinite(previous_states).all():
            raise ValueError("previous_states contains NaN or infinite values")
    if previous_states is not None and previous_states.shape != (len(trajectories), 41, 11):
        raise ValueError(
            f"previous_states must be {(len(trajectories), 41, 11)}; got {previous_states.shape}"
        )
    context = _scene_context(scene, config)
    plans = np.concatenate([scene.reference_trajectory[None], _as_40_knots(trajectories)])
    states_all = simulate(scene.ego_state, plans, config)
    m_all = evaluate_states(scene, states_all, config, context)
    ref = {k: v[0] for k, v in m_all.items()}
    m = {k: v[1:] for k, v in m_all.items()}
    states = states_all[1:]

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
    filtered = m
    if config.human_filter:
        human_key = (
            content_digest(
                scene.human_poses,
                scene.ego_state,
                scene.object_states,
                scene.object_valid,
                scene.object_sizes,
                scene.object_types,
                scene.red_lights,
            ),
            config,
        )
        cache = context["human"]
        if human_key not in cache:
            # NAVSIM simulates the human's 8 logged poses at 0.5 s (get_future_trajectory(8)), alone.
            cache[human_key] = _score_alone(scene, scene.human_poses[None], config, context)
            while len(cache) > 8:
                cache.pop(next(iter(cache)))
        filtered = aggregate.human_filtered(m, context["human"][human_key])
    m["epdms"] = aggregate.epdms(filtered, config)
    return ScoreResult(states=states, **m)


def _as_40_knots(poses: np.ndarray) -> np.ndarray:
    """8-pose plans -> the 40 knots the simulator's linear interpolation makes of them (same states), so
    that they share one batch with the 40-pose reference plan."""
    if poses.shape[1] == 40:
        return poses
    return reference_poses(np.zeros(3), poses)[:, 1:]  # the ego frame is the global frame at the origin
