"""What a planner may see of a scene, as NAVSIM splits a Scene from its AgentInput.

`agent_input(scene)` is the ONLY place that copies from a Scene into model inputs: the past and present
of the ego and of the tracked objects, the driving command, the static map without any route
information, and the traffic-light state at t0. Never the future (object_states[1:], red_lights, the
human and reference trajectories) nor the navigation ground truth (polygon_on_route, route_centerline).
Everything downstream of it (sensor_input.py) takes an AgentInput, so ground truth cannot reach a model
input by accident. Arrays are copied and read-only: an AgentInput shares no memory with its Scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import Scene


@dataclass(frozen=True)
class StaticMap:
    """The map as a planner's HD map gives it: typed polygons and lane centerlines, no route."""

    polygon_layers: np.ndarray  # (M,) int8 MapLayer
    polygon_vertices: np.ndarray  # (sum n_i, 2) global frame, open rings
    polygon_offsets: np.ndarray  # (M + 1,) int64
    centerline_vertices: np.ndarray  # (sum k_i, 2) global frame, in driving direction
    centerline_offsets: np.ndarray  # (M + 1,) int64

    @property
    def num_polygons(self) -> int:
        return len(self.polygon_layers)

    def polygon(self, index: int) -> np.ndarray:
        """(n, 2) open ring of polygon `index`."""
        return self.polygon_vertices[self.polygon_offsets[index] : self.polygon_offsets[index + 1]]

    def centerline(self, index: int) -> np.ndarray:
        """(k, 2) centerline of lane or connector `index` (empty for other layers)."""
        return self.centerline_vertices[self.centerline_offsets[index] : self.centerline_offsets[index + 1]]

    def indices(self, *layers: MapLayer) -> np.ndarray:
        return np.flatnonzero(np.isin(self.polygon_layers, [int(layer) for layer in layers]))


@dataclass(frozen=True)
class AgentInput:
    token: str  # only to seed the simulated sensor noise, so that a scene's inputs are reproducible
    ego_history: np.ndarray  # (4, 7) EGO_STATE_FIELDS at 2 Hz: t0-1.5, t0-1.0, t0-0.5, t0
    ego_past: np.ndarray  # (16, 7) EGO_STATE_FIELDS at 10 Hz: t0-1.5 ... t0 (last = t0)
    command: int  # DrivingCommand at t0
    object_types: np.ndarray  # (K,) int8 ObjectType
    object_sizes: np.ndarray  # (K, 3) length, width, height
    object_history: np.ndarray  # (16, K, 5) OBJECT_STATE_FIELDS, global, t0-1.5 ... t0 (last = t0)
    object_history_valid: np.ndarray  # (16, K) bool
    static_map: StaticMap
    red_lights_now: np.ndarray  # (M,) bool: connector m's light is red at t0

    @property
    def ego_pose(self) -> np.ndarray:
        """(3,) x, y, heading of the ego rear axle at t0 (global): the origin of every ego-frame input."""
        return self.ego_past[-1, :3]


def _frozen_copy(array: np.ndarray) -> np.ndarray:
    out = np.array(array, copy=True)
    out.setflags(write=False)
    return out


def agent_input(scene: Scene) -> AgentInput:
    """Copy from `scene` exactly what a planner may see (see the module docstring)."""
    road_map = scene.road_map
    static_map = StaticMap(
        polygon_layers=_frozen_copy(road_map.polygon_layers),
        polygon_vertices=_frozen_copy(road_map.polygon_vertices),
        polygon_offsets=_frozen_copy(road_map.polygon_offsets),
        centerline_vertices=_frozen_copy(road_map.centerline_vertices),
        centerline_offsets=_frozen_copy(road_map.centerline_offsets),
    )
    return AgentInput(
        token=str(scene.token),
        ego_history=_frozen_copy(scene.ego_history),
        ego_past=_frozen_copy(scene.ego_past),
        command=int(scene.command),
        object_types=_frozen_copy(scene.object_types),
        object_sizes=_frozen_copy(scene.object_sizes),
        object_history=_frozen_copy(scene.object_history),
        object_history_valid=_frozen_copy(scene.object_history_valid),
        static_map=static_map,
        red_lights_now=_frozen_copy(scene.red_lights_history[-1]),  # t0; red_lights[1:] is the future
    )
