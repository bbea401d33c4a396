"""Training targets of the perception heads and the imitation anchor, read from the Scene (ground truth).

These are NAVSIM Transfuser's targets (docs/method.md §2), exact at t0, with no sensor noise. They read the
Scene itself and never go through the AgentInput: inputs and targets are separate code paths.

`bev_semantic` (H, W) uint8, painted in this order (later classes overwrite earlier ones):
  0 background
  1 road: the drivable layers (ROADBLOCK, INTERSECTION, CARPARK_AREA), our counterpart of Transfuser's
    lane + intersection polygons (roadblocks are the unions of their lanes)
  2 walkways: CROSSWALK polygons
  3 centerlines: lane and lane-connector centerlines, one pixel wide
  4 static objects: traffic cones, barriers, construction-zone signs, generic objects
  5 vehicles: vehicles, and bicycles when `bicycles_as_vehicles` (NAVSIM paints VEHICLE only; here a
    cyclist is a road user the planner must keep clear of, and the input occupancy shows it anyway)
  6 pedestrians
`agent_boxes` (A, 5) float32: x, y, heading, length, width (t0 ego frame) of the A nearest vehicles
  (class 5's types) whose centre lies in the agent range, nearest first, zero-padded; `agent_valid` (A,).
`human_poses` (8, 3) float32: the logged ego future at 0.5 s (x, y, heading, t0 ego frame).
Grid and pixel convention: flowr2a.data.raster.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from flowr2a.data.raster import BevGrid, box_mask, polygon_mask, polyline_mask, wrap_angle
from flowr2a.world.road_map import DRIVABLE_LAYERS, LANE_LAYERS, MapLayer
from flowr2a.world.scene import ObjectType, Scene

STATIC_TYPES = (ObjectType.TRAFFIC_CONE, ObjectType.BARRIER, ObjectType.CZONE_SIGN, ObjectType.GENERIC_OBJECT)


class BevClass(IntEnum):
    BACKGROUND = 0
    ROAD = 1
    WALKWAY = 2
    CENTERLINE = 3
    STATIC_OBJECT = 4
    VEHICLE = 5
    PEDESTRIAN = 6


@dataclass(frozen=True)
class TargetConfig:
    grid: BevGrid = field(default_factory=BevGrid)  # of bev_semantic
    max_agents: int = 30  # A, Transfuser's agent queries
    agent_x_range: tuple[float, float] = (-16.0, 48.0)  # m, box centres outside are not targets
    agent_y_range: tuple[float, float] = (-32.0, 32.0)
    bicycles_as_vehicles: bool = True  # bicycles in class 5 and in agent_boxes

    def __post_init__(self):
        where = "features.targets"
        self.grid.validate(f"{where}.grid")
        if not (isinstance(self.max_agents, int) and self.max_agents >= 1):
            raise ValueError(f"{where}.max_agents={self.max_agents} must be an integer >= 1")
        for name in ("agent_x_range", "agent_y_range"):
            low, high = getattr(self, name)
            if not low < high:
                raise ValueError(f"{where}.{name}={[low, high]} must have low < high (m)")

    @property
    def vehicle_types(self) -> tuple[ObjectType, ...]:
        if self.bicycles_as_vehicles:
            return (ObjectType.VEHICLE, ObjectType.BICYCLE)
        return (ObjectType.VEHICLE,)


def target_specs(cfg: TargetConfig) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array `build_targets` returns."""
    return {
        "bev_semantic": (cfg.grid.shape, np.dtype(np.uint8)),
        "agent_boxes": ((cfg.max_agents, 5), np.dtype(np.float32)),
        "agent_valid": ((cfg.max_agents,), np.dtype(bool)),
        "human_poses": ((8, 3), np.dtype(np.float32)),
    }


def build_targets(scene: Scene, cfg: TargetConfig) -> dict[str, np.ndarray]:
    """`bev_semantic`, `agent_boxes`, `agent_valid` and `human_poses` of one scene (module docstring)."""
    boxes, types = _boxes_at_t0(scene)
    agent_boxes, agent_valid = _nearest_vehicles(boxes[np.isin(types, cfg.vehicle_types)], cfg)
    return {
        "bev_semantic": bev_semantic(scene, boxes, types, cfg),
        "agent_boxes": agent_boxes,
        "agent_valid": agent_valid,
        "human_poses": np.asarray(scene.human_poses, dtype=np.float32),
    }


def _boxes_at_t0(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(N, 5) ego-frame boxes x, y, heading, length, width and (N,) types of the objects present at t0."""
    present = np.asarray(scene.object_valid[0], dtype=bool)  # (K,)
    states = scene.object_states[0, present]  # (N, 5) t0 is step 0
    xy = scene.to_ego_frame(states[:, :2])  # (N, 2)
    heading = wrap_angle(states[:, 2] - scene.ego_state[2])  # (N,)
    boxes = np.concatenate([xy, heading[:, None], scene.object_sizes[present, :2]], axis=1)
    return boxes, np.asarray(scene.object_types)[present]


def bev_semantic(scene: Scene, boxes: np.ndarray, types: np.ndarray, cfg: TargetConfig) -> np.ndarray:
    """(H, W) uint8 BevClass map; `boxes` (N, 5) and `types` (N,) are the t0 objects in the ego frame."""
    road_map, grid = scene.road_map, cfg.grid
    rings = [scene.to_ego_frame(road_map.polygon(m)) for m in range(road_map.num_polygons)]
    centerlines = [scene.to_ego_frame(road_map.centerline(m)) for m in road_map.indices(*LANE_LAYERS)]
    layers = [
        (BevClass.ROAD, polygon_mask(grid, [rings[m] for m in road_map.indices(*DRIVABLE_LAYERS)])),
        (BevClass.WALKWAY, polygon_mask(grid, [rings[m] for m in road_map.indices(MapLayer.CROSSWALK)])),
        (BevClass.CENTERLINE, polyline_mask(grid, centerlines)),
        (BevClass.STATIC_OBJECT, box_mask(grid, boxes[np.isin(types, STATIC_TYPES)])),
        (BevClass.VEHICLE, box_mask(grid, boxes[np.isin(types, cfg.vehicle_types)])),
        (BevClass.PEDESTRIAN, box_mask(grid, boxes[types == ObjectType.PEDESTRIAN])),
    ]
    semantic = np.zeros(grid.shape, dtype=np.uint8)  # (H, W)
    for label, mask in layers:  # in class order: later classes overwrite earlier ones
        semantic[mask] = label
    return semantic


def _nearest_vehicles(boxes: np.ndarray, cfg: TargetConfig) -> tuple[np.ndarray, np.ndarray]:
    """(A, 5) float32 boxes of the A nearest vehicles in range, zero-padded, and (A,) bool validity."""
    (x0, x1), (y0, y1) = cfg.agent_x_range, cfg.agent_y_range
    x, y = boxes[:, 0], boxes[:, 1]
    inside = boxes[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)]  # (N', 5)
    order = np.argsort(np.hypot(inside[:, 0], inside[:, 1]), kind="stable")[: cfg.max_agents]
    agent_boxes = np.zeros((cfg.max_agents, 5), dtype=np.float32)
    agent_valid = np.zeros(cfg.max_agents, dtype=bool)
    agent_boxes[: len(order)] = inside[order]
    agent_valid[: len(order)] = True
    return agent_boxes, agent_valid
