"""A PDM-Closed-style reference planner: its plan normalises ego progress (docs/scoring.md §5).

Three paths (the route centerline and parallel offsets) x five IDM target speeds give 15 proposals. Each
is simulated and scored by our scorer against a constant-velocity forecast of the t0 objects and the t0
lights (what PDM-Closed can know), and the best v2 score without EC wins.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scorer import score
from flowr2a.world.config import ReferencePlannerConfig, WorldConfig
from flowr2a.world.generator import generate_log
from flowr2a.world.geometry import Path, offset_polyline
from flowr2a.world.road_map import LANE_LAYERS
from flowr2a.world.scene import Scene


def forecast_scene(scene: Scene) -> Scene:
    """Objects move at their t0 velocity along x, y; lights hold their t0 state (PDM-Closed's world)."""
    steps = scene.num_steps
    times = scene.object_states.shape[0]
    t = np.arange(times)[:, None] * 0.1
    start = scene.object_states[0]
    states = np.repeat(start[None], steps, axis=0)
    states[:, :, 0] = start[:, 0] + start[:, 3] * t
    states[:, :, 1] = start[:, 1] + start[:, 4] * t
    valid = np.repeat(scene.object_valid[:1], steps, axis=0)
    red = np.repeat(scene.red_lights[:1], steps, axis=0)
    # Its own proposals are scored against a standing plan as the reference (zero progress: the batch's EP
    # normaliser is then its best proposal's), which a scene from the world does not yet have.
    standing = np.zeros((40, 3))
    return dataclasses.replace(
        scene, object_states=states, object_valid=valid, red_lights=red, reference_trajectory=standing
    )


def _speed_limit(scene: Scene, cfg: ReferencePlannerConfig) -> float:
    road = scene.road_map
    lanes = road.indices(*LANE_LAYERS, on_route=True)
    limits = road.speed_limits[lanes]
    limits = limits[limits > 0]
    return float(limits.max()) if len(limits) else cfg.fallback_speed_limit


def _red_light_stops(scene: Scene, path: Path) -> list[float]:
    """Arclengths where the path enters an on-route connector that is red at t0."""
    import shapely

    stops = []
    road = scene.road_map
    for m in np.flatnonzero(scene.red_lights[0] & road.polygon_on_route):
        inside = shapely.contains_xy(shapely.Polygon(road.polygon(m)), path.points[:, 0], path.points[:, 1])
        if inside.any():
            stops.append(float(path.s[int(np.argmax(inside))]))
    return stops


def idm_rollouts(
    scene: Scene, paths: list[Path], target_speeds: np.ndarray, cfg: ReferencePlannerConfig
) -> np.ndarray:
    """(len(paths) x F, T, 3) global poses of IDM rides along each path from the ego's projection, one per
    target speed (path-major), all riders stepped together.

    The forecast objects move at constant velocity, so every refresh's object positions are known up front:
    they are projected onto each path once, and the loop is the IDM arithmetic alone.
    """
    forecast, sizes = scene.object_states[0], scene.object_sizes
    refreshes = np.arange(0, cfg.horizon_steps, cfg.lead_refresh_steps)  # (U,) steps that look for a lead
    # (R,) riders: path p, speed f at row p * F + f.
    path_of = np.repeat(np.arange(len(paths)), len(target_speeds))
    v_target = np.tile(target_speeds, len(paths))
    s = np.concatenate([np.full(len(target_speeds), float(path.project(scene.ego_state[None, :2])[0][0]))
                        for path in paths])  # fmt: skip
    v = np.full(len(s), float(scene.ego_state[3]))
    corridor = cfg.ego_half_width + 0.5 * sizes[:, 1]  # (K,)
    leads = [_lead_candidates(scene, path, refreshes, cfg) for path in paths]  # per path: (U, K) s, |d|, v
    s_obj = np.stack([lead[0] for lead in leads])[path_of]  # (R, U, K)
    in_corridor = (np.stack([lead[1] for lead in leads]) < corridor)[path_of]  # (R, U, K)
    along = np.stack([lead[2] for lead in leads])[path_of]  # (R, U, K)
    stops = [np.asarray(_red_light_stops(scene, path)) for path in paths]
    lead_gap, lead_speed = np.full(len(s), np.inf), np.zeros(len(s))
    arclengths = []
    for step in range(cfg.horizon_steps):
        if step % cfg.lead_refresh_steps == 0:
            u = step // cfg.lead_refresh_steps
            lead_gap, lead_speed = np.full(len(s), np.inf), np.zeros(len(s))
            if forecast.shape[0]:  # the forecast does not depend on the speed: projected once for all riders
                gaps = s_obj[:, u] - s[:, None] - cfg.ego_front - 0.5 * sizes[None, :, 0]  # (R, K)
                gaps = np.where((s_obj[:, u] > s[:, None]) & in_corridor[:, u], gaps, np.inf)
                nearest = gaps.argmin(1)
                rows = np.arange(len(s))
                lead_gap = gaps[rows, nearest]
                lead_speed = np.where(np.isfinite(lead_gap), along[rows, u, nearest], 0.0)
            lead_gap, lead_speed = _red_lights_ahead(s, path_of, stops, lead_gap, lead_speed, cfg)
        desired = (
            cfg.min_gap
            + v * cfg.headway
            + v * (v - lead_speed) / (2 * np.sqrt(cfg.max_accel * cfg.max_decel))
        )
        with np.errstate(divide="ignore"):
            interaction = np.where(
                np.isfinite(lead_gap),
                (np.maximum(desired, cfg.min_gap) / np.maximum(lead_gap, cfg.min_gap)) ** 2,
                0.0,
            )
        accel = cfg.max_accel * (1 - (v / np.maximum(v_target, 0.1)) ** cfg.exponent - interaction)
        v = np.maximum(0.0, v + np.clip(accel, -cfg.max_decel, cfg.max_accel) * cfg.dt)
        s = s + v * cfg.dt
        arclengths.append(s)
    ride = np.stack(arclengths, axis=1)  # (R, T)
    return np.concatenate([paths[p].pose_at(ride[path_of == p]) for p in range(len(paths))])  # (R, T, 3)


def _lead_candidates(scene: Scene, path: Path, refreshes: np.ndarray, cfg: ReferencePlannerConfig):
    """(U, K) arclength, |lateral offset| and speed along the path of every forecast object at each refresh."""
    forecast = scene.object_states[0]
    if not forecast.shape[0]:
        empty = np.zeros((len(refreshes), 0))
        return empty, empty, empty
    xy = forecast[None, :, :2] + (refreshes * cfg.dt)[:, None, None] * forecast[None, :, 3:5]  # (U, K, 2)
    s_obj, d_obj = path.project(xy.reshape(-1, 2))
    heading = path.pose_at(s_obj)[:, 2]
    along = np.maximum(
        0.0,
        forecast[:, 3] * np.cos(heading).reshape(xy.shape[:2])
        + forecast[:, 4] * np.sin(heading).reshape(xy.shape[:2]),
    )
    return s_obj.reshape(xy.shape[:2]), np.abs(d_obj).reshape(xy.shape[:2]), along


def _red_lights_ahead(s, path_of, stops, lead_gap, lead_speed, cfg: ReferencePlannerConfig):
    """Red lights at t0 are standing obstacles at the connector entry of each rider's path."""
    for p, path_stops in enumerate(stops):
        riders = path_of == p
        for stop in path_stops:
            gap = stop - s[riders] - cfg.ego_front
            closer = (gap > -0.5) & (gap < lead_gap[riders])
            lead_gap[riders] = np.where(closer, np.maximum(gap, 0.0), lead_gap[riders])
            lead_speed[riders] = np.where(closer, 0.0, lead_speed[riders])
    return lead_gap, lead_speed


def plan_reference(
    scene: Scene, cfg: ReferencePlannerConfig | None = None, scorer: ScorerConfig | None = None
) -> np.ndarray:
    """(40, 3) ego-frame reference plan; its proposals simulated and scored with the job's `scorer`."""
    cfg = cfg or ReferencePlannerConfig()
    limit = _speed_limit(scene, cfg)
    speeds = np.asarray(cfg.speed_fractions) * limit
    paths = [Path(offset_polyline(scene.road_map.route_centerline, offset)) for offset in cfg.lateral_offsets]
    global_poses = idm_rollouts(scene, paths, speeds, cfg)  # (paths x speeds, 40, 3)
    heading = np.angle(np.exp(1j * (global_poses[..., 2] - scene.ego_state[2])))
    ego = np.concatenate([scene.to_ego_frame(global_poses[..., :2]), heading[..., None]], axis=-1)
    # PDM-Closed scores its proposals together (one EP normaliser), with no history and no human filter.
    internal = dataclasses.replace(scorer or ScorerConfig(), ep_normalisation="batch", human_filter=False)
    r = score(forecast_scene(scene), ego, internal)
    w_ep, w_ttc, w_lk, w_hc, _ = internal.epdms_weights
    without_history = (
        r.nc
        * r.dac
        * r.ddc
        * r.tlc
        * (w_ep * r.ep + w_ttc * r.ttc + w_lk * r.lk + w_hc)
        / (w_ep + w_ttc + w_lk + w_hc)
    )  # HC = 1: PDM-Closed scores without the logged history
    return ego[int(np.argmax(without_history))]


def planned_log(
    world: WorldConfig,
    seed: int,
    split: str,
    log_index: int,
    scorer: ScorerConfig | None = None,
    frames: Sequence[int] | None = None,
) -> list[Scene]:
    """The scenes of one log with their reference plans (what NAVSIM's metric caching adds before scoring),
    planned by `world.reference_planner` with the job's `scorer` config; only the scenes of `frames` (in
    that order) when given: a plan costs a scoring of every candidate, so none is made for a scene unused."""
    scenes = generate_log(world, seed, split, log_index)
    if frames is not None:
        scenes = [scenes[frame] for frame in frames]
    plans = [plan_reference(scene, world.reference_planner, scorer) for scene in scenes]  # (40, 3) each
    return [dataclasses.replace(scene, reference_trajectory=plan) for scene, plan in zip(scenes, plans)]
