"""Seeded logs -> scenes. A log is one joint simulation of a layout's road users; its frames, 0.5 s apart,
are the scenes (so that two-frame comfort is defined), each cut as NAVSIM cuts a metric cache."""

from __future__ import annotations

import hashlib

import numpy as np

from flowr2a.world.agents import Agent
from flowr2a.world.config import WorldConfig
from flowr2a.world.geometry import Path
from flowr2a.world.log_simulator import Routes, step_agents
from flowr2a.world.map_builder import MapLayout, build_layout
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import DrivingCommand, Scene
from flowr2a.world.traffic import ego_route, make_ego, populate
from flowr2a.world.traffic_lights import RED, sample_plan

DT = 0.1
WARMUP = 3.0  # s simulated before the log starts, so that initial placements settle
HISTORY_STEPS = 16  # t0 - 1.5 s ... t0 at 0.1 s


def log_rng(seed: int, split: str, log_index: int) -> np.random.Generator:
    digest = hashlib.sha256(f"{seed}/{split}/{log_index}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def choose_scene_type(cfg: WorldConfig, rng: np.random.Generator) -> str:
    names = sorted(cfg.map.scene_type_weights)
    weights = np.array([cfg.map.scene_type_weights[n] for n in names], dtype=float)
    if (weights < 0).any() or weights.sum() <= 0:
        raise ValueError(
            f"world.map.scene_type_weights={cfg.map.scene_type_weights} must be >= 0 with a positive sum"
        )
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def run_log(
    agents: list[Agent], behaviour, plan, steps: int, cfg: WorldConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(steps, N, 5) box states of every agent (the ego is agents[0]) and (steps, 5) the ego's rear axle."""
    record = np.zeros((steps, len(agents), 5))
    ego_rear = np.zeros((steps, 5))  # x, y, heading, speed of the ego rear axle, lateral offset
    routes = Routes.of(agents)
    for k in range(steps):
        time = k * DT - WARMUP
        lateral = agents[0].lateral  # the ego's offset at `time`, before the step updates it
        boxes = step_agents(agents, time, DT, plan, cfg.traffic, behaviour, routes)
        record[k] = boxes
        ego = agents[0]
        # step_agents moved the agents already; the ego pose at `time` is the box minus the centre offset.
        h = boxes[0, 2]
        offset = ego.front - 0.5 * ego.size[0]
        ego_rear[k] = (
            boxes[0, 0] - offset * np.cos(h),
            boxes[0, 1] - offset * np.sin(h),
            h,
            np.hypot(*boxes[0, 3:5]),
            lateral,
        )
    return record, ego_rear


def ego_states(ego_rear: np.ndarray) -> np.ndarray:
    """(T, >=4) rear-axle x, y, heading, speed -> (T, 7) logged states with body-frame accelerations."""
    speed = ego_rear[:, 3]
    accel = np.gradient(speed, DT)
    yaw_rate = np.gradient(np.unwrap(ego_rear[:, 2]), DT)
    out = np.zeros((len(ego_rear), 7))
    out[:, :3] = ego_rear[:, :3]
    out[:, 3] = speed
    out[:, 5] = accel
    out[:, 6] = speed * yaw_rate
    return out


def route_centerline(
    layout: MapLayout, chain: list[str], lateral: float, lane_offsets: list[float]
) -> np.ndarray:
    """The route centerline from the ego's current lane (PDM: a path over route lanes from that lane)."""
    first = layout.lanes[chain[0]]
    if len(chain) == 1 and len(lane_offsets) > 1:
        lanes = layout.roadblocks[first.roadblock]
        own = lanes.index(chain[0])
        current = own - int(np.round(lateral / first.width))
        current = int(np.clip(current, 0, len(lanes) - 1))
        return layout.lanes[lanes[current]].centerline.copy()
    points = [layout.lanes[chain[0]].centerline]
    for lane_id in chain[1:]:
        points.append(layout.lanes[lane_id].centerline[1:])
    return np.concatenate(points)


def driving_command(centerline: np.ndarray, ego_xy: np.ndarray) -> int:
    """OpenScene's rule: the centerline pose 20 m ahead, in the frame of the current centerline pose."""
    path = Path(centerline)
    s_now, _ = path.project(ego_xy[None])
    if s_now[0] + 20.0 > path.length + 1e-6:
        return int(DrivingCommand.STRAIGHT) if path.length > 5.0 else int(DrivingCommand.UNKNOWN)
    here = path.pose_at(s_now)[0]
    ahead = path.pose_at(s_now + 20.0)[0]
    c, s = np.cos(here[2]), np.sin(here[2])
    dy = -s * (ahead[0] - here[0]) + c * (ahead[1] - here[1])
    if dy >= 2.0:
        return int(DrivingCommand.LEFT)
    if dy <= -2.0:
        return int(DrivingCommand.RIGHT)
    return int(DrivingCommand.STRAIGHT)


def generate_log(cfg: WorldConfig, seed: int, split: str, log_index: int) -> list[Scene]:
    """All frames of one log as scenes, without their reference plan (the scorer's EP normaliser, planned
    where NAVSIM plans it, before scoring: `flowr2a.sim.reference_planner.planned_log`). Deterministic in
    (seed, split, log_index) and the config."""
    rng = log_rng(seed, split, log_index)
    scene_type = choose_scene_type(cfg, rng)
    layout = build_layout(scene_type, cfg.map, rng).transform(
        rng.uniform(*cfg.map.placement_heading), rng.uniform(*cfg.map.placement_offset, 2)
    )
    route_blocks, chain = ego_route(layout, rng)
    ego, behaviour, _ = make_ego(layout, chain, cfg, rng)
    agents = [ego] + populate(layout, ego, chain, cfg, rng)
    plan = sample_plan(cfg.lights, rng) if layout.num_light_groups else None
    horizon = cfg.log.object_horizon_steps
    frames = cfg.log.frames_per_log
    steps = int(round((WARMUP + cfg.log.first_frame_time + 0.5 * (frames - 1)) / DT)) + horizon + 1
    record, ego_rear = run_log(agents, behaviour, plan, steps, cfg)
    ego_log = ego_states(ego_rear)
    connectors = [
        (m, lane.light_group)
        for m, lane in enumerate(layout.lanes.values())
        if lane.layer == MapLayer.LANE_CONNECTOR and lane.light_group is not None
    ]
    scenes, previous = [], None
    for frame in range(frames):
        t0 = cfg.log.first_frame_time + 0.5 * frame
        k0 = int(round((t0 + WARMUP) / DT))
        centerline = route_centerline(layout, chain, ego_rear[k0, 4], behaviour.lane_offsets)
        road_map = layout.to_road_map(route_blocks, centerline)
        token = hashlib.sha256(f"{seed}/{split}/{log_index}/{frame}".encode()).hexdigest()[:16]
        ego_state = ego_log[k0]
        distance = np.hypot(*(record[k0, 1:, :2] - ego_state[:2]).T)
        keep = 1 + np.flatnonzero(distance < cfg.log.object_range)
        times = t0 + DT * np.arange(-HISTORY_STEPS + 1, horizon)
        red = np.zeros((len(times), road_map.num_polygons), dtype=bool)
        for m, group in connectors:
            red[:, m] = plan.state(group, times) == RED
        scene = Scene(
            token=token,
            log_token=f"log_{seed}_{split}_{log_index}",
            frame_index=frame,
            previous_token=previous,
            scene_type=scene_type,
            road_map=road_map,
            ego_state=ego_state,
            ego_history=ego_log[k0 - 15 : k0 + 1 : 5],
            ego_past=ego_log[k0 - 15 : k0 + 1],
            human_future=_ego_frame_poses(ego_state, ego_log[k0 + 1 : k0 + 41, :3]),
            command=driving_command(centerline, ego_state[:2]),
            object_track_ids=tuple(agents[j].track_id for j in keep),
            object_types=np.array([agents[j].type for j in keep], dtype=np.int8),
            object_sizes=np.array([agents[j].size for j in keep]).reshape(-1, 3),
            object_states=record[k0 : k0 + horizon][:, keep],
            object_valid=np.ones((horizon, len(keep)), dtype=bool),
            object_history=record[k0 - 15 : k0 + 1][:, keep],
            object_history_valid=np.ones((HISTORY_STEPS, len(keep)), dtype=bool),
            red_lights=red[HISTORY_STEPS - 1 :],
            red_lights_history=red[:HISTORY_STEPS],
            reference_trajectory=None,
            seed=seed,
        )
        scenes.append(scene)
        previous = token
    return scenes


def _ego_frame_poses(ego_state: np.ndarray, poses: np.ndarray) -> np.ndarray:
    x0, y0, h0 = ego_state[:3]
    c, s = np.cos(h0), np.sin(h0)
    dx, dy = poses[:, 0] - x0, poses[:, 1] - y0
    heading = np.angle(np.exp(1j * (poses[:, 2] - h0)))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, heading], axis=1)

