"""A scene: one frame of a simulated log, everything a scorer or a planner's inputs need, as numpy arrays.

Time axis: step s is the time t0 + 0.1 s. `object_states[s]` is the log-replay (non-reactive) future of every
track; `object_history[h]` covers t0 - 1.5 s + 0.1 h (h = 0..15, the last one equals step 0).
Poses of the ego future (`human_future`, `reference_trajectory`) are in the ego rear-axle frame at t0, as a
NAVSIM agent outputs them; everything else is global.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from flowr2a.world.road_map import RoadMap

# Ego state vector used for the logged states (rear axle): x, y, heading, v_x, v_y, a_x, a_y (body frame).
EGO_STATE_FIELDS = ("x", "y", "heading", "vx", "vy", "ax", "ay")
# Object state vector per step: x, y (box centre), heading, v_x, v_y (global frame).
OBJECT_STATE_FIELDS = ("x", "y", "heading", "vx", "vy")


class ObjectType(IntEnum):
    VEHICLE = 0
    PEDESTRIAN = 1
    BICYCLE = 2
    TRAFFIC_CONE = 3
    BARRIER = 4
    CZONE_SIGN = 5
    GENERIC_OBJECT = 6


AGENT_TYPES = (ObjectType.VEHICLE, ObjectType.PEDESTRIAN, ObjectType.BICYCLE)


class DrivingCommand(IntEnum):
    LEFT = 0
    STRAIGHT = 1
    RIGHT = 2
    UNKNOWN = 3


@dataclass(frozen=True)
class Scene:
    token: str
    log_token: str
    frame_index: int  # position of this frame in its log; frames are 0.5 s apart
    previous_token: str | None  # the frame 0.5 s earlier in the same log (two-frame comfort), if any
    scene_type: str
    road_map: RoadMap
    ego_state: np.ndarray  # (7,) EGO_STATE_FIELDS at t0
    ego_history: np.ndarray  # (4, 7) logged 2 Hz states at t0-1.5, t0-1.0, t0-0.5, t0
    ego_past: np.ndarray  # (16, 7) logged 10 Hz states t0-1.5 ... t0
    human_future: np.ndarray  # (40, 3) logged ego poses at t0+0.1 ... t0+4.0 s, ego frame
    command: int  # DrivingCommand
    object_track_ids: tuple[str, ...]  # (K,)
    object_types: np.ndarray  # (K,) int8 ObjectType
    object_sizes: np.ndarray  # (K, 3) length, width, height
    object_states: np.ndarray  # (S, K, 5) OBJECT_STATE_FIELDS, steps 0 .. S-1
    object_valid: np.ndarray  # (S, K) bool: the track is observed at that step
    object_history: np.ndarray  # (16, K, 5) the past t0-1.5 ... t0
    object_history_valid: np.ndarray  # (16, K) bool
    red_lights: np.ndarray  # (S, M) bool: map polygon m is a lane connector whose light is red at step s
    red_lights_history: np.ndarray  # (16, M) bool
    # (40, 3) PDM-Closed-style reference plan, ego frame (EP normaliser); None as the world makes a scene:
    # the scorer's side plans it (`flowr2a.sim.reference_planner.planned_log`).
    reference_trajectory: np.ndarray | None
    seed: int

    def __post_init__(self):
        k = len(self.object_track_ids)
        m = self.road_map.num_polygons
        expected = {
            "ego_state": (7,),
            "ego_history": (4, 7),
            "ego_past": (16, 7),
            "human_future": (40, 3),
            "object_types": (k,),
            "object_sizes": (k, 3),
            "object_history": (16, k, 5),
            "object_history_valid": (16, k),
            "red_lights_history": (16, m),
            "reference_trajectory": (40, 3),
        }
        for name, shape in expected.items():
            if name == "reference_trajectory" and self.reference_trajectory is None:
                continue
            if getattr(self, name).shape != shape:
                raise ValueError(f"Scene.{name} has shape {getattr(self, name).shape}, expected {shape}")
        steps = self.object_states.shape[0]
        if self.object_states.shape != (steps, k, 5) or self.object_valid.shape != (steps, k):
            raise ValueError(
                f"Scene.object_states {self.object_states.shape} / object_valid {self.object_valid.shape} "
                f"do not match {k} tracks"
            )
        if self.red_lights.shape != (steps, m):
            raise ValueError(f"Scene.red_lights has shape {self.red_lights.shape}, expected {(steps, m)}")

    @property
    def num_steps(self) -> int:
        """Number of 0.1 s object steps from t0 (index 0) on."""
        return self.object_states.shape[0]

    @property
    def human_poses(self) -> np.ndarray:
        """(8, 3) the logged future at 0.5 s, as NAVSIM's `get_future_trajectory(8)`."""
        return self.human_future[4::5]

    # ----------------------------------------------------------------------------------------- frames
    def to_ego_frame(self, xy: np.ndarray) -> np.ndarray:
        """Global (..., 2) points into the ego rear-axle frame at t0."""
        x0, y0, h0 = self.ego_state[:3]
        c, s = np.cos(h0), np.sin(h0)
        dx, dy = xy[..., 0] - x0, xy[..., 1] - y0
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)

    def poses_to_global(self, poses: np.ndarray) -> np.ndarray:
        """Ego-frame (..., 3) poses into global (..., 3) poses (SE(2) about the t0 rear axle)."""
        x0, y0, h0 = self.ego_state[:3]
        c, s = np.cos(h0), np.sin(h0)
        x = x0 + c * poses[..., 0] - s * poses[..., 1]
        y = y0 + s * poses[..., 0] + c * poses[..., 1]
        return np.stack([x, y, poses[..., 2] + h0], axis=-1)

    # ---------------------------------------------------------------------------------- persistence
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Every field as a named numpy array (the map flattened as `road_map.<field>`; a scene not planned
        yet stores an empty (0, 3) reference plan)."""
        arrays = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "road_map":
                for map_field in dataclasses.fields(value):
                    arrays[f"road_map.{map_field.name}"] = np.asarray(getattr(value, map_field.name))
            elif field.name == "previous_token":
                arrays[field.name] = np.asarray("" if value is None else value)
            elif field.name == "reference_trajectory" and value is None:
                arrays[field.name] = np.zeros((0, 3))
            else:
                arrays[field.name] = np.asarray(value)
        return arrays

    @classmethod
    def from_arrays(cls, data) -> Scene:
        """Inverse of `to_arrays`; `data` is any mapping of names to arrays (a dict, an open npz)."""
        map_kwargs = {f.name: data[f"road_map.{f.name}"] for f in dataclasses.fields(RoadMap)}
        map_kwargs["polygon_ids"] = tuple(str(s) for s in map_kwargs["polygon_ids"])
        kwargs = {f.name: data[f.name] for f in dataclasses.fields(cls) if f.name != "road_map"}
        for name in ("token", "log_token", "scene_type"):
            kwargs[name] = str(kwargs[name])
        for name in ("frame_index", "command", "seed"):
            kwargs[name] = int(kwargs[name])
        kwargs["previous_token"] = str(kwargs["previous_token"]) or None
        if len(kwargs["reference_trajectory"]) == 0:
            kwargs["reference_trajectory"] = None
        kwargs["object_track_ids"] = tuple(str(s) for s in kwargs["object_track_ids"])
        return cls(road_map=RoadMap(**map_kwargs), **kwargs)

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, **self.to_arrays())

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        with np.load(path, allow_pickle=False) as data:
            return cls.from_arrays(data)
