"""Road users of a log: who they are, where they drive, and how they are placed in a layout."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flowr2a.world.config import BoxSize, RoadUserConfig, TrafficConfig
from flowr2a.world.geometry import Path
from flowr2a.world.map_builder import MapLayout
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import ObjectType


@dataclass
class Driver:
    """Longitudinal behaviour of a path-following agent (IDM)."""

    desired_speed: float
    headway: float
    max_accel: float
    comfort_decel: float
    min_gap: float
    max_decel: float
    ignores_lights: bool = False
    max_lateral_accel: float = 3.0  # m/s^2: slows for curves ahead to keep v^2 |kappa| below this
    brake_time: float | None = None  # log time of a sudden slow-down (the future is not in the history)
    brake_speed: float = 0.0


@dataclass
class Agent:
    track_id: str
    type: ObjectType
    size: np.ndarray  # (3,) length, width, height
    # Path agents (vehicles, bicycles, the ego) drive `path` at lateral offset `lateral`; the reference point
    # on the path is the box centre, or the rear axle for the ego (`front` = reference -> front bumper).
    path: Path | None = None
    s: float = 0.0
    speed: float = 0.0
    lateral: float = 0.0
    front: float = 0.0
    heading_offset: float = 0.0  # heading relative to the path (the ego while it moves sideways)
    accel: float = 0.0
    driver: Driver | None = None
    stop_lines: list[tuple[float, int]] = field(default_factory=list)  # (arclength, light group)
    # Walkers: straight line from `start` to `end` at `walk_speed`, leaving at `walk_time`.
    start: np.ndarray | None = None
    end: np.ndarray | None = None
    walk_speed: float = 0.0
    walk_time: float = 0.0
    walked: float = 0.0  # m along the line so far (walkers wait while a vehicle is in their way)
    walking: bool = False
    # Static objects and parked vehicles.
    pose: np.ndarray | None = None

    @property
    def kind(self) -> str:
        if self.path is not None:
            return "path"
        return "walker" if self.start is not None else "static"


def lane_path(layout: MapLayout, lane_ids: list[str]) -> tuple[Path, list[tuple[float, int]]]:
    """Chain lane centerlines into one path; stop lines sit `stop_setback` before a signalised connector."""
    points, stops, length = [], [], 0.0
    for lane_id in lane_ids:
        lane = layout.lanes[lane_id]
        if lane.layer == MapLayer.LANE_CONNECTOR and lane.light_group is not None:
            stops.append((length - layout.stop_setback, lane.light_group))
        chunk = lane.centerline if not points else lane.centerline[1:]
        if points:
            length += float(np.linalg.norm(chunk[0] - points[-1][-1]))
        length += float(np.linalg.norm(np.diff(chunk, axis=0), axis=1).sum())
        points.append(chunk)
    return Path(np.concatenate(points)), stops


def random_lane_chain(layout: MapLayout, start_lane: str, rng: np.random.Generator) -> list[str]:
    chain = [start_lane]
    while layout.lanes[chain[-1]].successors and len(chain) < 4:
        chain.append(str(rng.choice(layout.lanes[chain[-1]].successors)))
    return chain


# Which RoadUserConfig field holds each kind's size ranges.
SIZE_FIELD = {
    ObjectType.VEHICLE: "vehicle_size",
    ObjectType.BICYCLE: "bicycle_size",
    ObjectType.PEDESTRIAN: "pedestrian_size",
    ObjectType.TRAFFIC_CONE: "cone_size",
    ObjectType.BARRIER: "barrier_size",
    ObjectType.GENERIC_OBJECT: "generic_object_size",
}


def sample_size(kind: ObjectType, users: RoadUserConfig, rng: np.random.Generator) -> np.ndarray:
    """(3,) length, width, height, each uniform in its range."""
    size: BoxSize = getattr(users, SIZE_FIELD[kind])
    return np.array([rng.uniform(*size.length), rng.uniform(*size.width), rng.uniform(*size.height)])


def sample_driver(cfg: TrafficConfig, limit: float, rng: np.random.Generator) -> Driver:
    return Driver(
        desired_speed=limit * rng.uniform(*cfg.vehicle_speed_factor),
        headway=rng.uniform(*cfg.idm_headway),
        max_accel=cfg.idm_max_accel,
        comfort_decel=cfg.idm_comfort_decel,
        min_gap=cfg.idm_min_gap,
        max_decel=cfg.idm_max_decel,
        max_lateral_accel=cfg.max_lateral_accel,
    )
