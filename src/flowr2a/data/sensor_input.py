"""Model inputs from an AgentInput: a simulated perception BEV and the ego status (docs/method.md §2).

The world has no cameras or LiDAR, so the BEV input stands in for them: what a tracker and an HD map
would give, imperfectly. Objects are seen only within `sensor_range` of the ego, are missed with
`detection_dropout`, and their boxes jitter; the road cues lose random patches. The noise is a pure
function of (token, seed), so that labeling and training see the same inputs for a scene, and differs
from scene to scene. Grid and pixel convention: flowr2a.data.raster (x forward = up, y left = left).

`bev_input` (C, H, W) uint8, values 0/1, channels (`input_channels(cfg)`):
  0 .. F-1   occupancy of every object's box at each of `history_frames` (oldest first), t0 ego frame
  F          drivable area (ROADBLOCK, INTERSECTION, CARPARK_AREA polygons), with dropout patches
  F + 1      lane and lane-connector centerlines, one pixel wide, with dropout patches
  F + 2      lane connectors whose light is red at t0 (their polygons)
  F + 3      crosswalks
`ego_status` (11 F,) float32: per frame, oldest first, x, y, heading in the t0 ego frame, vx, vy and
  ax, ay in that frame's own body frame (as logged), and the t0 command one-hot (4) — a Scene keeps the
  command of t0 only, so every frame carries it.
`command` () int8: the DrivingCommand at t0.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from flowr2a.data.agent_input import AgentInput, StaticMap
from flowr2a.data.raster import (
    BevGrid,
    box_mask,
    polygon_mask,
    polyline_mask,
    rectangle_mask,
    to_ego_frame,
    wrap_angle,
)
from flowr2a.world.road_map import DRIVABLE_LAYERS, LANE_LAYERS, MapLayer
from flowr2a.world.scene import DrivingCommand

HISTORY_STEPS = 16  # the 10 Hz history t0-1.5 ... t0 of a Scene (index 15 = t0)
HISTORY_DT = 0.1  # s between history steps
MAP_CHANNELS = ("drivable_area", "centerlines", "red_lights", "crosswalks")
EGO_STATUS_PER_FRAME = 3 + 2 + 2 + len(DrivingCommand)  # pose, velocity, acceleration, command one-hot


@dataclass(frozen=True)
class InputConfig:
    grid: BevGrid = field(default_factory=BevGrid)
    history_frames: tuple[int, ...] = (0, 5, 10, 15)  # indices into the 10 Hz history: t0-1.5, -1, -0.5, t0
    sensor_range: float = 50.0  # m from the ego at that frame; objects farther away are not seen
    detection_dropout: float = 0.05  # probability that an object is missed in one frame
    position_noise_std: float = 0.2  # m, per axis, of a seen box centre, per frame
    heading_noise_std: float = 0.05  # rad, of a seen box heading, per frame
    road_dropout_patches: int = 2  # candidate patches per road channel (drivable area, centerlines)
    road_dropout_probability: float = 0.5  # that a candidate patch is cut out
    road_dropout_size: tuple[float, float] = (4.0, 12.0)  # m, each side drawn uniformly in this range
    seed: int = 0  # with the scene token, seeds all of the noise above

    def __post_init__(self):
        where = "features.inputs"
        self.grid.validate(f"{where}.grid")
        frames = tuple(self.history_frames)
        if (
            not frames
            or any(not isinstance(f, int) or not 0 <= f < HISTORY_STEPS for f in frames)
            or any(b <= a for a, b in zip(frames, frames[1:]))
        ):
            raise ValueError(
                f"{where}.history_frames={list(frames)} must be increasing integers in 0 .. {HISTORY_STEPS - 1}"
            )
        for name in ("detection_dropout", "road_dropout_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{where}.{name}={value} is a probability; allowed: [0, 1]")
        for name in ("position_noise_std", "heading_noise_std"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{where}.{name}={value} must be a finite number >= 0")
        if not self.sensor_range > 0.0:
            raise ValueError(f"{where}.sensor_range={self.sensor_range} must be > 0 m")
        if not (isinstance(self.road_dropout_patches, int) and self.road_dropout_patches >= 0):
            raise ValueError(
                f"{where}.road_dropout_patches={self.road_dropout_patches} must be an integer >= 0"
            )
        low, high = self.road_dropout_size
        if not 0.0 <= low <= high:
            raise ValueError(f"{where}.road_dropout_size={[low, high]} must satisfy 0 <= low <= high (m)")

    @property
    def num_channels(self) -> int:
        return len(self.history_frames) + len(MAP_CHANNELS)


def input_channels(cfg: InputConfig) -> tuple[str, ...]:
    """Names of the `bev_input` channels, in order (e.g. 'objects_t-1.5', ..., 'objects_t0', 'drivable_area')."""
    names = []
    for frame in cfg.history_frames:
        seconds = (frame - (HISTORY_STEPS - 1)) * HISTORY_DT
        names.append("objects_t0" if frame == HISTORY_STEPS - 1 else f"objects_t{seconds:+.1f}")
    return (*names, *MAP_CHANNELS)


def input_specs(cfg: InputConfig) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array `build_inputs` returns."""
    height, width = cfg.grid.shape
    return {
        "bev_input": ((cfg.num_channels, height, width), np.dtype(np.uint8)),
        "ego_status": ((EGO_STATUS_PER_FRAME * len(cfg.history_frames),), np.dtype(np.float32)),
        "command": ((), np.dtype(np.int8)),
    }


def build_inputs(agent_input: AgentInput, cfg: InputConfig) -> dict[str, np.ndarray]:
    """`bev_input`, `ego_status` and `command` of one scene (see the module docstring)."""
    object_rng, road_rng = _noise_streams(agent_input.token, cfg.seed)
    origin = agent_input.ego_pose
    occupancy = _object_occupancy(agent_input, cfg, origin, object_rng)  # (F, H, W)
    road = _map_channels(agent_input.static_map, agent_input.red_lights_now, cfg.grid, origin)  # (4, H, W)
    road[:2] &= ~_road_dropout(cfg, road_rng)  # drivable area and centerlines lose patches
    bev = np.concatenate([occupancy, road], axis=0).astype(np.uint8)  # (C, H, W)
    return {
        "bev_input": bev,
        "ego_status": ego_status(agent_input, cfg.history_frames),
        "command": np.asarray(agent_input.command, dtype=np.int8),
    }


def ego_status(agent_input: AgentInput, frames: tuple[int, ...]) -> np.ndarray:
    """(11 F,) float32: per history frame x, y, heading (t0 ego frame), vx, vy, ax, ay, command one-hot."""
    if not 0 <= agent_input.command < len(DrivingCommand):
        raise ValueError(
            f"command={agent_input.command} is not a DrivingCommand (0 .. {len(DrivingCommand) - 1})"
        )
    origin = agent_input.ego_pose
    states = agent_input.ego_past[list(frames)]  # (F, 7)
    xy = to_ego_frame(states[:, :2], origin)  # (F, 2)
    heading = wrap_angle(states[:, 2] - origin[2])  # (F,)
    command = np.eye(len(DrivingCommand))[agent_input.command]  # (4,)
    rows = np.concatenate(
        [xy, heading[:, None], states[:, 3:7], np.broadcast_to(command, (len(frames), len(command)))], axis=1
    )  # (F, 11)
    return rows.reshape(-1).astype(np.float32)


def _noise_streams(token: str, seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for object and road noise, a pure function of (token, seed): changing one
    noise knob never reshuffles the other's draws."""
    digest = hashlib.sha256(f"{token}/{seed}".encode()).digest()
    objects, road = np.random.SeedSequence(int.from_bytes(digest[:16], "little")).spawn(2)
    return np.random.default_rng(objects), np.random.default_rng(road)


def _object_occupancy(
    agent_input: AgentInput, cfg: InputConfig, origin: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(F, H, W) bool: the boxes the simulated tracker reports at each history frame, t0 ego frame."""
    frames = list(cfg.history_frames)
    history = agent_input.object_history[frames]  # (F, K, 5)
    num_frames, num_objects = history.shape[:2]
    # All draws are made, whatever the knobs, so that the stream stays aligned across configs.
    missed = rng.random((num_frames, num_objects)) < cfg.detection_dropout  # (F, K)
    position_noise = rng.standard_normal((num_frames, num_objects, 2)) * cfg.position_noise_std
    heading_noise = rng.standard_normal((num_frames, num_objects)) * cfg.heading_noise_std
    ego_xy = agent_input.ego_past[frames, None, :2]  # (F, 1, 2): the sensor moves with the ego
    in_range = np.linalg.norm(history[..., :2] - ego_xy, axis=-1) <= cfg.sensor_range  # (F, K)
    seen = agent_input.object_history_valid[frames] & in_range & ~missed  # (F, K)

    centres = to_ego_frame(history[..., :2], origin) + position_noise  # (F, K, 2)
    headings = history[..., 2] - origin[2] + heading_noise  # (F, K)
    sizes = np.broadcast_to(agent_input.object_sizes[None, :, :2], (num_frames, num_objects, 2))
    boxes = np.concatenate([centres, headings[..., None], sizes], axis=-1)  # (F, K, 5)
    return np.stack([box_mask(cfg.grid, boxes[f][seen[f]]) for f in range(num_frames)])


def _map_channels(
    static_map: StaticMap, red_now: np.ndarray, grid: BevGrid, origin: np.ndarray
) -> np.ndarray:
    """(4, H, W) bool: drivable area, centerlines, red-light connectors at t0, crosswalks (exact)."""
    vertices = to_ego_frame(static_map.polygon_vertices, origin)  # (V, 2)
    lines = to_ego_frame(static_map.centerline_vertices, origin)  # (L, 2)
    rings = np.split(vertices, static_map.polygon_offsets[1:-1])  # M rings
    centerlines = np.split(lines, static_map.centerline_offsets[1:-1])
    drivable = polygon_mask(grid, [rings[m] for m in static_map.indices(*DRIVABLE_LAYERS)])
    lanes = polyline_mask(grid, [centerlines[m] for m in static_map.indices(*LANE_LAYERS)])
    red = polygon_mask(grid, [rings[m] for m in np.flatnonzero(red_now)])
    crosswalks = polygon_mask(grid, [rings[m] for m in static_map.indices(MapLayer.CROSSWALK)])
    return np.stack([drivable, lanes, red, crosswalks])


def _road_dropout(cfg: InputConfig, rng: np.random.Generator) -> np.ndarray:
    """(2, H, W) bool: the patches cut out of the drivable-area and centerline channels."""
    height, width = cfg.grid.shape
    count = cfg.road_dropout_patches
    active = rng.random((2, count)) < cfg.road_dropout_probability  # (2, P)
    centre = rng.random((2, count, 2)) * np.array([height, width])  # (2, P, 2) row, col
    low, high = cfg.road_dropout_size
    half = 0.5 * rng.uniform(low, high, size=(2, count, 2)) / cfg.grid.resolution  # (2, P, 2) px
    corners = np.round(np.concatenate([centre - half, centre + half], axis=-1)).astype(int)  # r0 c0 r1 c1
    rectangles = corners[..., [0, 2, 1, 3]]  # (2, P, 4) row0, row1, col0, col1
    return np.stack([rectangle_mask(cfg.grid, rectangles[ch][active[ch]]) for ch in range(2)])
