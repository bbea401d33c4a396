"""The procedural world: deterministic, well-formed scenes; strict configs."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import shapely

from flowr2a.sim.geometry import rectangles_intersect
from flowr2a.sim.reference_planner import planned_log
from flowr2a.world.agents import Agent
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import DT, WARMUP, choose_scene_type, generate_log, log_rng
from flowr2a.world.geometry import Path as Polyline
from flowr2a.world.geometry import bezier
from flowr2a.world.log_simulator import (
    PathAgents,
    Routes,
    box_states,
    idm_acceleration,
    nearest_obstacles,
    preview_curvature,
    step_agents,
    stop_line_obstacle,
)
from flowr2a.world.map_builder import build_layout
from flowr2a.world.path_set import PathSet
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import DrivingCommand, ObjectType, Scene
from flowr2a.world.traffic import ego_route, make_ego, populate
from flowr2a.world.traffic_lights import RED, YELLOW, sample_plan

CFG = WorldConfig()


@pytest.fixture(scope="module")
def logs():
    return [generate_log(CFG, 3, "train", i) for i in range(8)]


def test_same_seed_same_scenes_and_different_seeds_differ():
    a = planned_log(CFG, 11, "train", 2)
    b = planned_log(CFG, 11, "train", 2)
    for x, y in zip(a, b):
        assert x.token == y.token
        np.testing.assert_array_equal(x.object_states, y.object_states)
        np.testing.assert_array_equal(x.road_map.polygon_vertices, y.road_map.polygon_vertices)
        np.testing.assert_array_equal(x.reference_trajectory, y.reference_trajectory)
    c = generate_log(CFG, 12, "train", 2)
    assert c[0].token != a[0].token
    assert not np.array_equal(c[0].ego_state, a[0].ego_state)


def test_frames_are_consecutive_half_seconds_of_one_log(logs):
    for frames in logs:
        assert [s.frame_index for s in frames] == list(range(CFG.log.frames_per_log))
        assert frames[0].previous_token is None
        for before, after in zip(frames, frames[1:]):
            assert after.previous_token == before.token and after.log_token == before.log_token
            # the ego state 0.5 s later is the logged human pose at 0.5 s
            np.testing.assert_allclose(
                before.poses_to_global(before.human_future[4])[:2], after.ego_state[:2], atol=1e-6
            )


def test_scene_contents_are_well_formed(logs):
    types = set()
    for frames in logs:
        for scene in frames:
            types.add(scene.scene_type)
            rm = scene.road_map
            for i in range(rm.num_polygons):
                assert shapely.Polygon(rm.polygon(i)).is_valid, rm.polygon_ids[i]
            assert rm.polygon_on_route.any() and len(rm.route_centerline) >= 2
            assert scene.command in set(DrivingCommand)
            np.testing.assert_allclose(scene.ego_history[-1], scene.ego_state)
            assert np.isfinite(scene.human_future).all() and np.isfinite(scene.object_states).all()
            assert np.abs(scene.human_future[0, :2]).max() < 3.0  # 0.1 s from the ego
            k = len(scene.object_track_ids)
            assert len(set(scene.object_track_ids)) == k
            # lights are only ever red on lane connectors
            red_layers = rm.polygon_layers[scene.red_lights.any(0)]
            assert (red_layers == MapLayer.LANE_CONNECTOR).all()
    assert len(types) >= 3


def test_no_object_overlaps_the_ego_at_t0(logs):
    for frames in logs:
        for s in frames:
            k = len(s.object_track_ids)
            h = s.ego_state[2]
            centre = s.ego_state[:2] + 1.461 * np.array([np.cos(h), np.sin(h)])
            overlap = rectangles_intersect(
                np.repeat(centre[None], k, 0),
                np.full(k, h),
                np.repeat([[2.588, 1.1485]], k, 0),
                s.object_states[0, :, :2],
                s.object_states[0, :, 2],
                0.5 * s.object_sizes[:, :2],
            )
            assert not overlap.any(), [s.object_track_ids[i] for i in np.flatnonzero(overlap)]


def test_save_and_load_round_trip(tmp_path, logs):
    scene = logs[0][1]
    scene.save(tmp_path / "scene.npz")
    back = Scene.load(tmp_path / "scene.npz")
    assert back.token == scene.token and back.previous_token == scene.previous_token
    assert back.road_map.polygon_ids == scene.road_map.polygon_ids
    np.testing.assert_array_equal(back.object_states, scene.object_states)
    np.testing.assert_array_equal(back.red_lights, scene.red_lights)


def test_bad_world_configs_are_rejected():
    with pytest.raises(ValueError, match="unknown keys \\['lanes'\\] in world.map"):
        WorldConfig.from_dict({"map": {"lanes": 3}})
    with pytest.raises(ValueError, match="empty range"):
        WorldConfig.from_dict({"traffic": {"pedestrians": [5, 2]}})
    with pytest.raises(ValueError, match="unknown keys"):
        WorldConfig.from_dict({"wrld": {}})
    with pytest.raises(ValueError, match="scene_type_weights"):
        generate_log(WorldConfig.from_dict({"map": {"scene_type_weights": {"straight": 0.0}}}), 0, "train", 0)


def test_conf_files_match_the_dataclass_defaults():
    import yaml

    from flowr2a.sim.config import ScorerConfig

    root = Path(__file__).resolve().parents[1] / "conf"
    assert WorldConfig.from_dict(yaml.safe_load((root / "world/default.yaml").read_text())) == WorldConfig()
    assert ScorerConfig.from_dict(yaml.safe_load((root / "sim/navsim.yaml").read_text())) == ScorerConfig()


# The log simulation one agent at a time, on the scalar `Path` methods: the reference that the vectorised
# step (log_simulator.py, path_set.py, walkers.py) must match bit for bit.


def reference_boxes(agents: list[Agent]) -> np.ndarray:
    out = np.zeros((len(agents), 5))
    for n, agent in enumerate(agents):
        if agent.kind == "path":
            x, y, h = agent.path.pose_at(np.asarray(agent.s), agent.lateral)
            h = h + agent.heading_offset
            centre_offset = agent.front - 0.5 * agent.size[0]
            c, s = np.cos(h), np.sin(h)
            out[n] = (x + centre_offset * c, y + centre_offset * s, h, agent.speed * c, agent.speed * s)
        elif agent.kind == "walker":
            unit = (agent.end - agent.start) / np.linalg.norm(agent.end - agent.start)
            xy = agent.start + agent.walked * unit
            v = unit * agent.walk_speed * agent.walking
            out[n] = (xy[0], xy[1], np.arctan2(unit[1], unit[0]), v[0], v[1])
        else:
            out[n, :3] = agent.pose
    return out


def reference_nearest_obstacle(i, agents, boxes, time, plan, cfg) -> tuple[float, float, bool]:
    """(gap, speed along the path) of the nearest obstacle ahead of agent i, stop lines included, and
    whether it is a predicted intrusion."""
    agent = agents[i]
    others = np.array([j for j in range(len(agents)) if j != i])
    best_gap, best_speed, intrusion = np.inf, 0.0, False
    now = boxes[others]
    path_heading = agent.path.pose_at(np.asarray(agent.s))[2]
    crossing = np.abs(np.angle(np.exp(1j * (now[:, 2] - path_heading)))) > np.deg2rad(30)
    moving = np.hypot(now[:, 3], now[:, 4]) > 0.3
    times = np.arange(1, int(cfg.yield_horizon / cfg.yield_step + 1e-9) + 1) * cfg.yield_step
    yielding = crossing & moving
    predicted = now[yielding, None, :2] + times[None, :, None] * now[yielding, None, 3:5]  # (Jc, T, 2)
    points = np.concatenate([now[:, :2], predicted.reshape(-1, 2)])
    owners = np.concatenate([others, np.repeat(others[yielding], len(times))])
    tau = np.concatenate([np.zeros(len(others)), np.tile(times, int(yielding.sum()))])
    owner_crossing = np.concatenate([crossing, np.ones(len(tau) - len(others), dtype=bool)])
    here = agent.path.pose_at(np.asarray(agent.s))[:2]
    near = np.hypot(*(points - here).T) < cfg.obstacle_lookahead + 10.0
    s_p, d_p = np.full(len(points), -np.inf), np.full(len(points), np.inf)
    if near.any():
        window = (agent.s - 5.0, agent.s + cfg.obstacle_lookahead + 10.0)
        s_p[near], d_p[near] = agent.path.project(points[near], window)
    sizes = np.array([agents[j].size for j in owners])
    half_extent = np.where(owner_crossing, 0.5 * np.hypot(sizes[:, 0], sizes[:, 1]), 0.5 * sizes[:, 0])
    corridor = 0.5 * (agent.size[1] + sizes[:, 1]) + 0.3
    gap = s_p - agent.s - agent.front - half_extent
    ahead = (s_p > agent.s) & (gap < cfg.obstacle_lookahead) & (np.abs(d_p - agent.lateral) < corridor)
    ahead &= (tau == 0) | (gap < agent.speed * tau + 12.0)
    if ahead.any():
        k = np.flatnonzero(ahead)[np.argmin(gap[ahead])]
        best_gap, intrusion = gap[k], tau[k] > 0
        if tau[k] == 0:
            heading = agent.path.pose_at(np.asarray(s_p[k]))[2]
            along = boxes[owners[k], 3] * np.cos(heading) + boxes[owners[k], 4] * np.sin(heading)
            best_speed = max(0.0, along)
    if plan is not None and not agent.driver.ignores_lights:
        for s_stop, group in agent.stop_lines:
            stop_gap = s_stop - agent.s - agent.front
            if stop_gap < -0.5 or stop_gap > cfg.obstacle_lookahead:
                continue
            state = plan.state(group, np.asarray(time))
            stoppable = agent.speed**2 / (2.0 * agent.driver.comfort_decel) < stop_gap
            if (state == RED or (state == YELLOW and stoppable)) and max(stop_gap, 0.0) < best_gap:
                best_gap, best_speed, intrusion = max(stop_gap, 0.0), 0.0, False
    return best_gap, best_speed, intrusion


def reference_curvature(agent: Agent, curve_preview: float) -> float:
    ahead = agent.s + np.linspace(0.0, max(10.0, curve_preview * agent.speed), 9)
    return float(np.abs(agent.path.curvature_at(ahead)).max())


def reference_walker_step(walker, agents, boxes, time, dt, clearance) -> None:
    distance = float(np.linalg.norm(walker.end - walker.start))
    walker.walking = False
    if time < walker.walk_time or walker.walked >= distance:
        return
    unit = (walker.end - walker.start) / distance
    ahead = walker.start + min(distance, walker.walked + walker.walk_speed * dt) * unit
    for other, box in zip(agents, boxes):
        if other.kind != "path" or other.type == ObjectType.PEDESTRIAN:
            continue
        dx, dy = ahead - box[:2]
        along = abs(dx * np.cos(box[2]) + dy * np.sin(box[2]))
        across = abs(-dx * np.sin(box[2]) + dy * np.cos(box[2]))
        margin = clearance + 0.5 * walker.size[1]
        if along <= 0.5 * other.size[0] + margin and across <= 0.5 * other.size[1] + margin:
            return
    walker.walked = min(distance, walker.walked + walker.walk_speed * dt)
    walker.walking = True


def reference_step(agents, time, dt, plan, cfg, ego_behaviour):
    """Advance the agents by dt; the boxes at `time` and, per path agent, its nearest obstacle (gap, lead
    speed, predicted) and preview curvature."""
    boxes = reference_boxes(agents)
    accels, obstacles, curvatures = {}, {}, {}
    for i, agent in enumerate(agents):
        if agent.kind == "path":
            obstacles[i] = reference_nearest_obstacle(i, agents, boxes, time, plan, cfg)
            curvatures[i] = reference_curvature(agent, cfg.curve_preview)
            accels[i] = idm_acceleration(agent, *obstacles[i][:2], time, curvatures[i])
            if agent.track_id == "ego":
                ego_behaviour.update_lateral(agent, agents, boxes, time, dt)
    for agent in agents:
        if agent.kind == "walker":
            reference_walker_step(agent, agents, boxes, time, dt, cfg.walker_clearance)
    for i, accel in accels.items():
        agent = agents[i]
        agent.accel = accel
        new_speed = max(0.0, agent.speed + accel * dt)
        agent.s += 0.5 * (agent.speed + new_speed) * dt
        agent.speed = new_speed
    return boxes, obstacles, curvatures


def log_agents(seed: int, split: str, log_index: int):
    """The road users, ego lateral behaviour and signal plan of a log, as generate_log draws them."""
    rng = log_rng(seed, split, log_index)
    layout = build_layout(choose_scene_type(CFG, rng), CFG.map, rng)
    layout = layout.transform(rng.uniform(-np.pi, np.pi), rng.uniform(-500, 500, 2))
    _, chain = ego_route(layout, rng)
    ego, behaviour, _ = make_ego(layout, chain, CFG, rng)
    agents = [ego] + populate(layout, ego, chain, CFG, rng)
    plan = sample_plan(CFG.lights, rng) if layout.num_light_groups else None
    return agents, behaviour, plan


def test_vectorised_step_matches_the_agent_at_a_time_reference():
    """Every box, gap, lead speed and curvature of logs of all four scene types, exactly."""
    cfg, seen = CFG.traffic, {"gap": 0, "lead": 0, "predicted": 0, "stop": 0, "walking": 0, "waiting": 0}
    for log_index in (0, 2, 3, 4):  # straight, curve (two lanes), 4-way and T junction (signals, walkers)
        agents, behaviour, plan = log_agents(3, "train", log_index)
        ref_agents, ref_behaviour = copy.deepcopy((agents, behaviour))
        routes = Routes.of(agents)
        for k in range(50):
            time = k * DT - WARMUP
            drivers = PathAgents.of(agents, routes)
            boxes = box_states(agents, routes, drivers)
            gaps, lead_speeds = nearest_obstacles(routes, drivers, boxes, cfg)
            curvature = preview_curvature(routes.paths, drivers.s, drivers.speed, cfg.curve_preview)
            ref_boxes, ref_obstacles, ref_curvatures = reference_step(
                ref_agents, time, DT, plan, cfg, ref_behaviour
            )
            np.testing.assert_array_equal(boxes, ref_boxes)
            for a, i in enumerate(routes.path_index):
                got = stop_line_obstacle(agents[i], gaps[a], lead_speeds[a], time, plan, {}, cfg)
                gap, lead_speed, predicted = ref_obstacles[i]
                assert got == (gap, lead_speed), (log_index, k, i, got, ref_obstacles[i])
                assert curvature[a] == ref_curvatures[i], (log_index, k, i)
                seen["gap"] += np.isfinite(gap)
                seen["lead"] += lead_speed > 0
                seen["predicted"] += predicted
                seen["stop"] += gap < gaps[a]
            step_agents(agents, time, DT, plan, cfg, behaviour, routes)
            seen["walking"] += sum(agents[n].walking for n in routes.walkers.index)
            seen["waiting"] += sum(not agents[n].walking for n in routes.walkers.index)
    assert min(seen.values()) > 0, seen  # every branch of the step was taken somewhere


def test_path_set_matches_path_methods():
    rng = np.random.default_rng(0)
    paths = [Polyline(bezier(*rng.uniform(-50, 50, (4, 2)), spacing=spacing)) for spacing in (0.5, 1.0) * 5]
    paths.append(Polyline(np.array([[0.0, 0.0], [3.0, 1.0]])))  # a single segment
    path_set = PathSet.of(paths)
    length = np.array([p.length for p in paths])
    for trial in range(20):
        s = rng.uniform(-10.0, length + 10.0)  # past both ends too
        if trial % 3 == 0:
            s = np.array([p.s[rng.integers(len(p.s))] for p in paths])  # on a vertex
        lateral = rng.normal(0.0, 2.0, len(paths))
        pose = path_set.pose_at(s, np.stack([lateral, np.zeros_like(lateral)], axis=1))  # (A, 2, 3)
        for a, path in enumerate(paths):
            np.testing.assert_array_equal(pose[a, 0], path.pose_at(np.asarray(s[a]), lateral[a]))
            np.testing.assert_array_equal(pose[a, 1], path.pose_at(np.asarray(s[a])))
        ahead = rng.uniform(-5.0, length[:, None] + 5.0, (len(paths), 9))
        ahead[:, 0] = s + 1.0
        curvature = path_set.curvature_at(ahead)
        for a, path in enumerate(paths):
            np.testing.assert_array_equal(curvature[a], path.curvature_at(ahead[a]))
        windows = path_set.window(s - 5.0, s + 80.0)
        rows, xy = rng.integers(0, len(paths), 50), rng.uniform(-60.0, 60.0, (50, 2))
        s_p, d_p = windows.project(rows, xy)
        assert (windows.distance_lower_bound(rows, xy) <= np.abs(d_p) + 1e-9).all()
        np.testing.assert_array_equal(
            path_set.heading_at(rows, s_p), [paths[a].pose_at(v)[2] for a, v in zip(rows, s_p)]
        )
        for p, a in enumerate(rows):
            expected = paths[a].project(xy[p : p + 1], (s[a] - 5.0, s[a] + 80.0))
            assert (s_p[p], d_p[p]) == (expected[0][0], expected[1][0])
