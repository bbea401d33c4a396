"""The PDM-Closed-style reference plan: IDM rides along the route centerline and its offsets behind the
forecast objects and before red lights, all riders stepped at once, as one rider at a time would be."""

from __future__ import annotations

import numpy as np

from builders import EGO_Y, VEHICLE, constant_velocity, make_scene, rect
from flowr2a.sim.reference_planner import _red_light_stops, idm_rollouts, plan_reference
from flowr2a.world.config import ReferencePlannerConfig, WorldConfig
from flowr2a.world.generator import generate_log
from flowr2a.world.geometry import Path, offset_polyline
from flowr2a.world.road_map import MapLayer


def one_rider(scene, path: Path, target_speed: float, cfg: ReferencePlannerConfig) -> np.ndarray:
    """(T, 3) poses of a single IDM rider, step by step, as the planner's maths reads."""
    forecast, sizes = scene.object_states[0], scene.object_sizes
    s, v = float(path.project(scene.ego_state[None, :2])[0][0]), float(scene.ego_state[3])
    stops = _red_light_stops(scene, path)
    gap, lead = np.inf, 0.0
    poses = []
    for step in range(cfg.horizon_steps):
        if step % cfg.lead_refresh_steps == 0:
            gap, lead = np.inf, 0.0
            for k in range(len(forecast)):
                xy = forecast[k, :2] + step * cfg.dt * forecast[k, 3:5]
                s_k, d_k = path.project(xy[None])
                heading = path.pose_at(s_k)[0, 2]
                g = s_k[0] - s - cfg.ego_front - 0.5 * sizes[k, 0]
                if s_k[0] > s and abs(d_k[0]) < cfg.ego_half_width + 0.5 * sizes[k, 1] and g < gap:
                    gap = g
                    lead = max(0.0, forecast[k, 3] * np.cos(heading) + forecast[k, 4] * np.sin(heading))
            for stop in stops:
                g = stop - s - cfg.ego_front
                if -0.5 < g < gap:
                    gap, lead = max(g, 0.0), 0.0
        desired = (
            cfg.min_gap + v * cfg.headway + v * (v - lead) / (2 * np.sqrt(cfg.max_accel * cfg.max_decel))
        )
        interaction = (max(desired, cfg.min_gap) / max(gap, cfg.min_gap)) ** 2 if np.isfinite(gap) else 0.0
        accel = cfg.max_accel * (1 - (v / max(target_speed, 0.1)) ** cfg.exponent - interaction)
        v = max(0.0, v + float(np.clip(accel, -cfg.max_decel, cfg.max_accel)) * cfg.dt)
        s = s + v * cfg.dt
        poses.append(path.pose_at(np.array(s)))
    return np.stack(poses)


def test_all_riders_at_once_match_one_rider_at_a_time():
    cfg = ReferencePlannerConfig()
    speeds = np.array([3.0, 8.0, 14.0])
    checked = 0
    for log in range(4):
        scene = generate_log(WorldConfig(), 3, "test", log)[1]
        paths = [Path(offset_polyline(scene.road_map.route_centerline, o)) for o in (0.0, -1.0)]
        together = idm_rollouts(scene, paths, speeds, cfg)  # (2 x 3, T, 3)
        for p, path in enumerate(paths):
            for f, speed in enumerate(speeds):
                np.testing.assert_allclose(
                    together[p * 3 + f], one_rider(scene, path, speed, cfg), rtol=0, atol=1e-9
                )
                checked += 1
        assert len(scene.object_track_ids) > 0
    assert checked == 24


def test_the_plan_stops_behind_a_stopped_vehicle_and_before_a_red_light():
    stopped = {"type": VEHICLE, "states": constant_velocity(30.0, EGO_Y), "length": 4.5}
    plan = plan_reference(make_scene([stopped], ego_speed=10.0))
    assert plan[-1, 0] < 30.0 - 2.25 - 4.049 + 0.5  # the front bumper stays behind the car's rear
    assert plan[-1, 0] > 5.0  # and it does drive up to it
    connector = ("connector", MapLayer.LANE_CONNECTOR, rect(40, 60, -7, -3.5), True)
    red = make_scene(ego_speed=10.0, extra=[connector], red={"connector": slice(0, 61)})
    free = make_scene(ego_speed=10.0, extra=[connector])
    assert plan_reference(red)[-1, 0] < 40.0 - 4.049 + 0.5 < plan_reference(free)[-1, 0]
