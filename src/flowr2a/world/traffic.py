"""Populate a layout with the ego and every other road user of a log."""

from __future__ import annotations

import numpy as np

from flowr2a.world.agents import Agent, lane_path, random_lane_chain, sample_driver, sample_size
from flowr2a.world.config import WorldConfig
from flowr2a.world.expert import EgoBehaviour, sample_expert
from flowr2a.world.map_builder import MapLayout
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import ObjectType

EGO_SIZE = np.array([5.176, 2.297, 1.777])
EGO_FRONT = 4.049  # rear axle -> front bumper (Pacifica)


def ego_route(layout: MapLayout, rng: np.random.Generator) -> tuple[list[str], list[str]]:
    """(route roadblocks, the ego's lane chain along them)."""
    roadblocks, ego_block = layout.route_options[int(rng.integers(len(layout.route_options)))]
    if len(roadblocks) == 1:
        return roadblocks, [str(rng.choice(layout.roadblocks[ego_block]))]
    connectors = layout.roadblocks[roadblocks[1]]
    connector = str(rng.choice(connectors))
    inbound = next(lid for lid in layout.roadblocks[ego_block] if connector in layout.lanes[lid].successors)
    return roadblocks, [inbound, connector, layout.lanes[connector].successors[0]]


def make_ego(layout: MapLayout, chain: list[str], cfg: WorldConfig, rng: np.random.Generator):
    users = cfg.road_users
    path, stops = lane_path(layout, chain)
    first = layout.lanes[chain[0]]
    driver, deviations = sample_expert(cfg.expert, users, first.speed_limit, rng)
    if len(chain) > 1:  # start before the junction so that the frames see the approach or the turn
        entry = stops[0][0] if stops else first.length - layout.stop_setback
        start_s = max(users.ego_min_start, entry - rng.uniform(*users.ego_junction_approach))
    else:
        start_s = rng.uniform(*users.ego_road_start)
    ego = Agent(
        "ego",
        ObjectType.VEHICLE,
        EGO_SIZE.copy(),
        path=path,
        s=start_s,
        speed=driver.desired_speed * rng.uniform(*users.ego_speed_fraction),
        front=EGO_FRONT,
        driver=driver,
        stop_lines=stops,
    )
    lanes = layout.roadblocks[first.roadblock]
    own = lanes.index(chain[0])
    offsets = [(own - j) * first.width for j in range(len(lanes))] if len(chain) == 1 else [0.0]
    behaviour = EgoBehaviour(
        lane_offsets=offsets,
        trigger_distance=cfg.expert.lane_change_trigger,
        change_duration=rng.uniform(*cfg.expert.lane_change_duration),
        wander_length=users.ego_wander_length,
        wander_amplitude=rng.uniform(*cfg.expert.wander_amplitude) if deviations["wanders"] else 0.0,
        wander_phase=rng.uniform(0, 2 * np.pi),
    )
    behaviour.settle(ego)
    return ego, behaviour, deviations


def _jitter(traffic, rng: np.random.Generator) -> float:
    """Drivers are never exactly on the lane centre (exact collinearity also makes NAVSIM's unclipped
    arccos angle tests NaN, a case real logs do not produce)."""
    return float(
        np.clip(
            rng.normal(0.0, traffic.lateral_jitter), -2 * traffic.lateral_jitter, 2 * traffic.lateral_jitter
        )
    )


def _free(position_s: float, taken: list[float], gap: float) -> bool:
    return all(abs(position_s - t) > gap for t in taken)


def populate(
    layout: MapLayout, ego: Agent, ego_chain: list[str], cfg: WorldConfig, rng: np.random.Generator
) -> list[Agent]:
    """Every non-ego road user, placed without overlaps with the ego or each other."""
    traffic, users = cfg.traffic, cfg.road_users
    end_margin = users.spawn_lane_end_margin
    agents: list[Agent] = []
    counter = {"n": 0}

    def new_id(prefix: str) -> str:
        counter["n"] += 1
        return f"{prefix}_{counter['n']:03d}"

    taken: dict[str, list[float]] = {lid: [] for lid in layout.lanes}
    # Keep the ego's neighbourhood on its first lane clear.
    ego_lane = ego_chain[0]
    taken[ego_lane].append(ego.s)

    if rng.random() < traffic.lead_vehicle_probability:
        lead_s = ego.s + rng.uniform(*users.lead_gap)
        if lead_s < layout.lanes[ego_lane].length - end_margin:
            driver = sample_driver(traffic, layout.lanes[ego_lane].speed_limit, rng)
            if rng.random() < traffic.lead_brake_probability:
                driver.brake_time = rng.uniform(*users.lead_brake_time)
                driver.brake_speed = driver.desired_speed * rng.uniform(*users.lead_brake_speed_fraction)
            path, stops = lane_path(layout, ego_chain)
            agents.append(
                Agent(
                    new_id("veh"),
                    ObjectType.VEHICLE,
                    sample_size(ObjectType.VEHICLE, users, rng),
                    path=path,
                    s=lead_s,
                    speed=min(ego.speed, driver.desired_speed),
                    driver=driver,
                    stop_lines=stops,
                )
            )
            agents[-1].front = 0.5 * agents[-1].size[0]
            agents[-1].lateral = _jitter(traffic, rng)
            taken[ego_lane].append(lead_s)

    lanes = [lane for lane in layout.lanes.values() if lane.layer == MapLayer.LANE]
    for lane in lanes:
        length = lane.length
        count = rng.poisson(rng.uniform(*traffic.vehicles_per_100m) * length / 100.0)
        for _ in range(count):
            s = rng.uniform(0.0, length - end_margin)
            if not _free(s, taken[lane.id], users.vehicle_spacing):
                continue
            taken[lane.id].append(s)
            chain = random_lane_chain(layout, lane.id, rng)
            path, stops = lane_path(layout, chain)
            driver = sample_driver(traffic, lane.speed_limit, rng)
            size = sample_size(ObjectType.VEHICLE, users, rng)
            agents.append(
                Agent(
                    new_id("veh"),
                    ObjectType.VEHICLE,
                    size,
                    path=path,
                    s=s,
                    speed=driver.desired_speed * rng.uniform(*users.vehicle_speed_fraction),
                    front=0.5 * size[0],
                    lateral=_jitter(traffic, rng),
                    driver=driver,
                    stop_lines=stops,
                )
            )

    rightmost = [layout.lanes[ids[-1]] for rb, ids in layout.roadblocks.items() if not rb.startswith("conn")]
    for _ in range(int(rng.integers(traffic.parked_vehicles[0], traffic.parked_vehicles[1] + 1))):
        lane = rightmost[int(rng.integers(len(rightmost)))]
        length = lane.length
        s = rng.uniform(users.parked_lane_margin, length - users.parked_lane_margin)
        if not _free(s, taken[lane.id], users.parked_spacing):
            continue
        taken[lane.id].append(s)
        size = sample_size(ObjectType.VEHICLE, users, rng)
        path = lane_path(layout, [lane.id])[0]
        offset = -(0.5 * lane.width - 0.5 * size[1] + rng.uniform(*users.parked_kerb_overhang))  # on the kerb
        agents.append(
            Agent(new_id("parked"), ObjectType.VEHICLE, size, pose=path.pose_at(np.asarray(s), offset))
        )

    if rng.random() < traffic.static_obstacle_probability:
        on_ego_lane = rng.random() < users.static_on_ego_lane_probability
        lane = layout.lanes[ego_lane] if on_ego_lane else lanes[int(rng.integers(len(lanes)))]
        length = lane.length
        ahead_of = ego.s if lane.id == ego_lane else 0.0
        s = min(length - end_margin, ahead_of + rng.uniform(*users.static_distance))
        if _free(s, taken[lane.id], users.static_spacing):
            taken[lane.id].append(s)
            path = lane_path(layout, [lane.id])[0]
            kind = ObjectType(
                rng.choice([ObjectType.TRAFFIC_CONE, ObjectType.BARRIER, ObjectType.GENERIC_OBJECT])
            )
            count = users.cone_count if kind == ObjectType.TRAFFIC_CONE else 1
            lateral = rng.uniform(*users.static_lateral_offset)
            for k in range(count):
                aside = users.cone_step_aside * k * np.sign(lateral + 1e-9)
                pose = path.pose_at(np.asarray(s + users.cone_spacing * k), lateral - aside)
                if kind == ObjectType.BARRIER:
                    pose[2] += np.pi / 2  # across the lane
                agents.append(Agent(new_id("static"), kind, sample_size(kind, users, rng), pose=pose))

    for _ in range(int(rng.integers(traffic.pedestrians[0], traffic.pedestrians[1] + 1))):
        crossing = layout.crossings[int(rng.integers(len(layout.crossings)))]
        start, end = (crossing.start, crossing.end) if rng.random() < 0.5 else (crossing.end, crossing.start)
        jitter = rng.normal(0.0, users.pedestrian_position_std, 2)
        agents.append(
            Agent(
                new_id("ped"),
                ObjectType.PEDESTRIAN,
                sample_size(ObjectType.PEDESTRIAN, users, rng),
                start=start + jitter,
                end=end + jitter,
                walk_speed=rng.uniform(*users.pedestrian_walk_speed),
                walk_time=rng.uniform(*users.pedestrian_start_time),
            )
        )
    if rng.random() < traffic.jaywalker_probability:  # someone stepping out in front of the ego
        ahead = ego.path.pose_at(np.asarray(ego.s + rng.uniform(*users.jaywalker_distance)))
        normal = np.array([-np.sin(ahead[2]), np.cos(ahead[2])])
        side = rng.choice([-1.0, 1.0])
        half_crossing = users.jaywalker_half_crossing
        agents.append(
            Agent(
                new_id("ped"),
                ObjectType.PEDESTRIAN,
                sample_size(ObjectType.PEDESTRIAN, users, rng),
                start=ahead[:2] + side * half_crossing * normal,
                end=ahead[:2] - side * half_crossing * normal,
                walk_speed=rng.uniform(*users.jaywalker_walk_speed),
                walk_time=rng.uniform(*users.jaywalker_start_time),
            )
        )

    if rng.random() < traffic.bicycle_probability:
        lane = rightmost[int(rng.integers(len(rightmost)))]
        length = lane.length
        s = rng.uniform(0.0, length - users.bicycle_lane_end_margin)
        if _free(s, taken[lane.id], users.bicycle_spacing):
            chain = random_lane_chain(layout, lane.id, rng)
            path, stops = lane_path(layout, chain)
            driver = sample_driver(traffic, rng.uniform(*users.bicycle_speed_limit), rng)
            size = sample_size(ObjectType.BICYCLE, users, rng)
            agents.append(
                Agent(
                    new_id("bike"),
                    ObjectType.BICYCLE,
                    size,
                    path=path,
                    s=s,
                    speed=driver.desired_speed,
                    lateral=-(0.5 * lane.width - users.bicycle_edge_offset),
                    front=0.5 * size[0],
                    driver=driver,
                    stop_lines=stops,
                )
            )
    return agents
