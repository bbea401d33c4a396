"""World configuration: map shapes, traffic, lights, the expert driver, where road users start and how big
they are, and how logs are cut into scenes.

`conf/world/*.yaml` holds the same fields; `WorldConfig.from_dict` builds one from a Hydra node.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from flowr2a.config_utils import from_dict


@dataclass(frozen=True)
class MapConfig:
    scene_type_weights: dict = field(
        default_factory=lambda: {
            "straight": 0.2,
            "curve": 0.2,
            "intersection_4way": 0.35,
            "intersection_t": 0.25,
        }
    )
    lane_width: tuple[float, float] = (3.2, 3.8)
    forward_lanes: tuple[int, int] = (1, 3)  # inclusive range of same-direction lanes
    oncoming_lanes: tuple[int, int] = (1, 2)
    arm_length: float = 110.0  # m, each junction arm
    road_length: float = 260.0  # m, straight and curved roads
    junction_margin: float = 3.0  # m added to the widest arm half-width to size the junction
    junction_kerb_margin: float = 1.0  # m of drivable area beyond each connector's edges
    curve_radius: tuple[float, float] = (30.0, 90.0)
    curve_angle_deg: tuple[float, float] = (35.0, 110.0)
    speed_limit: tuple[float, float] = (11.0, 16.7)  # m/s (40-60 km/h)
    unsignalised_probability: float = 0.15
    crosswalk_width: float = 3.0
    sidewalk_offset: float = 2.0  # m beyond the road edge where pedestrians walk
    curve_lead_in: tuple[float, float] = (40.0, 90.0)  # m of straight road before a curve begins
    crossing_position: tuple[float, float] = (60.0, 160.0)  # m along a road of its two mid-block crossings
    # Where a layout lies in the global frame: its rotation (rad) and its offset (m, each axis), so that no
    # planner can read the scene type from absolute coordinates.
    placement_heading: tuple[float, float] = (-math.pi, math.pi)
    placement_offset: tuple[float, float] = (-500.0, 500.0)


@dataclass(frozen=True)
class LightConfig:
    green: tuple[float, float] = (6.0, 14.0)  # s
    yellow: float = 3.0
    all_red: float = 1.0


@dataclass(frozen=True)
class TrafficConfig:
    vehicles_per_100m: tuple[float, float] = (0.6, 2.2)  # per lane
    lead_vehicle_probability: float = 0.6
    lead_brake_probability: float = 0.35  # the lead brakes hard at a random time
    parked_vehicles: tuple[int, int] = (0, 4)
    static_obstacle_probability: float = 0.25  # cones / barrier / debris in a lane
    pedestrians: tuple[int, int] = (0, 6)
    jaywalker_probability: float = 0.3
    bicycle_probability: float = 0.35
    vehicle_speed_factor: tuple[float, float] = (0.7, 1.05)
    idm_headway: tuple[float, float] = (1.0, 2.0)
    idm_min_gap: float = 2.0
    idm_max_accel: float = 1.5
    idm_comfort_decel: float = 2.5
    idm_max_decel: float = 8.0
    yield_horizon: float = 3.0  # s: agents yield to others predicted to enter their corridor
    yield_step: float = 0.5  # s between those predictions
    obstacle_lookahead: float = 70.0  # m along the path in which obstacles count
    curve_preview: float = 4.0  # s of travel over which drivers look for curves
    walker_clearance: float = 0.5  # m a pedestrian keeps from a vehicle's box before stepping on
    max_lateral_accel: float = 3.0  # m/s^2 in curves
    lateral_jitter: float = 0.15  # m, std of a vehicle's offset from its lane centre


@dataclass(frozen=True)
class ExpertConfig:
    speed_factor: tuple[float, float] = (0.8, 1.08)
    headway: tuple[float, float] = (1.0, 1.8)
    max_accel: tuple[float, float] = (1.0, 2.2)
    comfort_decel: tuple[float, float] = (2.0, 3.5)
    max_lateral_accel: tuple[float, float] = (2.0, 3.2)  # m/s^2 in curves
    lane_change_duration: tuple[float, float] = (3.0, 4.5)
    lane_change_trigger: float = 40.0  # m to a blocking obstacle
    # Rule deviations: the human mostly, not always, obeys the rules.
    speeding_probability: float = 0.08
    speeding_factor: tuple[float, float] = (1.15, 1.35)
    run_light_probability: float = 0.06
    wander_probability: float = 0.12
    wander_amplitude: tuple[float, float] = (0.15, 0.45)  # m
    tailgate_probability: float = 0.08


@dataclass(frozen=True)
class LogConfig:
    frames_per_log: int = 4  # consecutive frames, 0.5 s apart
    first_frame_time: float = 2.0  # s into the log (leaves 1.5 s of history plus margin)
    object_horizon_steps: int = 61  # 0.1 s steps of log-replay future from t0 (6 s: TTC-time needs 5.3 s)
    object_range: float = 100.0  # m around the ego at t0

    def __post_init__(self):
        if self.object_horizon_steps < 53:  # 41 states + the 1.2 s projection of the TTC-time array
            raise ValueError(f"world.log.object_horizon_steps={self.object_horizon_steps} must be >= 53")
        if self.frames_per_log < 1 or self.first_frame_time < 1.5:
            raise ValueError(
                f"world.log.frames_per_log={self.frames_per_log} must be >= 1 and first_frame_time="
                f"{self.first_frame_time} >= 1.5 s (the ego history)"
            )


@dataclass(frozen=True)
class ReferencePlannerConfig:
    """PDM-Closed-style planner whose plan normalises EP (docs/scoring.md §5); stored in every scene."""

    lateral_offsets: tuple[float, ...] = (0.0, -1.0, 1.0)
    speed_fractions: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    fallback_speed_limit: float = 15.0
    min_gap: float = 1.0
    headway: float = 1.5
    max_accel: float = 1.5
    max_decel: float = 3.0
    exponent: float = 10.0
    lead_refresh_steps: int = 2
    horizon_steps: int = 40
    dt: float = 0.1
    ego_front: float = 4.049
    ego_half_width: float = 1.1485


@dataclass(frozen=True)
class BoxSize:
    """Uniform ranges (m) of one kind of road user's box."""

    length: tuple[float, float]
    width: tuple[float, float]
    height: tuple[float, float]


@dataclass(frozen=True)
class RoadUserConfig:
    """Where each road user of a log starts, how big it is and how fast it goes: the draws of
    `flowr2a.world.traffic` beside the rates in `traffic` and the expert's tastes in `expert`. A range
    (low, high) is drawn uniformly; distances along a lane are arclengths, times are log times (t0 of the
    first frame is `log.first_frame_time`, the simulation starts WARMUP = 3 s before 0)."""

    # ---- the ego (the expert)
    ego_junction_approach: tuple[float, float] = (15.0, 95.0)  # m before its first stop line / lane end
    ego_road_start: tuple[float, float] = (60.0, 110.0)  # m along its lane on a road without a junction
    ego_min_start: float = 5.0  # m from the start of its first lane, at least
    ego_speed_fraction: tuple[float, float] = (0.4, 1.0)  # of its desired speed, at the start
    ego_min_gap: float = 2.5  # m, the IDM standstill gap
    ego_max_decel: float = 8.0  # m/s^2, the IDM's hardest braking
    ego_wander_length: float = 60.0  # m of travel per cycle of its in-lane wander
    tailgate_headway: float = 0.5  # s, instead of expert.headway when it tailgates
    tailgate_min_gap: float = 1.5  # m, instead of ego_min_gap when it tailgates
    speeding_lateral_accel_factor: float = 1.5  # on expert.max_lateral_accel when it speeds
    # ---- vehicles: the ego's lead, then the traffic on every lane
    spawn_lane_end_margin: float = 5.0  # m before a lane's end where no vehicle or obstacle is placed
    lead_gap: tuple[float, float] = (10.0, 45.0)  # m ahead of the ego
    lead_brake_time: tuple[float, float] = (2.0, 9.0)  # s: when a braking lead brakes
    lead_brake_speed_fraction: tuple[float, float] = (0.0, 0.4)  # of its desired speed, what it brakes to
    vehicle_spacing: float = 14.0  # m between vehicles placed on one lane
    vehicle_speed_fraction: tuple[float, float] = (0.5, 1.0)  # of their desired speed, at the start
    vehicle_size: BoxSize = field(default_factory=lambda: BoxSize((4.2, 5.2), (1.8, 2.1), (1.5, 1.9)))
    # ---- parked vehicles, on the rightmost lane of a road
    parked_lane_margin: float = 10.0  # m from either end of the lane
    parked_spacing: float = 10.0  # m from any other user placed on the lane
    parked_kerb_overhang: tuple[float, float] = (0.2, 0.6)  # m of the box beyond the lane's right edge
    # ---- a static obstacle: cones in a row, a barrier across the lane, or debris
    static_on_ego_lane_probability: float = 0.5  # on the ego's lane ahead of it, else on any lane
    static_distance: tuple[float, float] = (20.0, 70.0)  # m ahead of the ego (or from the lane's start)
    static_spacing: float = 8.0  # m from any other user placed on the lane
    static_lateral_offset: tuple[float, float] = (-0.8, 0.8)  # m from the lane centre (left +)
    cone_count: int = 4
    cone_spacing: float = 1.5  # m along the lane between cones
    cone_step_aside: float = 0.4  # m each further cone steps back towards (and across) the lane centre
    cone_size: BoxSize = field(default_factory=lambda: BoxSize((0.35, 0.45), (0.35, 0.45), (0.6, 0.8)))
    barrier_size: BoxSize = field(default_factory=lambda: BoxSize((1.8, 3.0), (0.4, 0.6), (0.8, 1.1)))
    generic_object_size: BoxSize = field(default_factory=lambda: BoxSize((0.5, 1.2), (0.5, 1.0), (0.3, 0.8)))
    # ---- pedestrians on the crossings, and the jaywalker stepping out in front of the ego
    pedestrian_position_std: float = 0.7  # m, per axis, of the walking line's offset from the crossing's
    pedestrian_walk_speed: tuple[float, float] = (1.0, 1.6)  # m/s
    pedestrian_start_time: tuple[float, float] = (-4.0, 10.0)  # s they set off (<= -3: from the start)
    jaywalker_distance: tuple[float, float] = (25.0, 60.0)  # m ahead of the ego along its path
    jaywalker_half_crossing: float = 7.0  # m either side of the ego's path where the line starts and ends
    jaywalker_walk_speed: tuple[float, float] = (1.2, 2.0)  # m/s
    jaywalker_start_time: tuple[float, float] = (1.0, 7.0)  # s: when they step out
    pedestrian_size: BoxSize = field(default_factory=lambda: BoxSize((0.5, 0.8), (0.5, 0.8), (1.6, 1.9)))
    # ---- a bicycle, on the rightmost lane of a road
    bicycle_lane_end_margin: float = 20.0  # m before the lane's end where it is not placed
    bicycle_spacing: float = 12.0  # m from any other user placed on the lane
    bicycle_speed_limit: tuple[float, float] = (3.0, 6.0)  # m/s (times traffic.vehicle_speed_factor)
    bicycle_edge_offset: float = 0.7  # m from the lane's right edge to its path
    bicycle_size: BoxSize = field(default_factory=lambda: BoxSize((1.7, 1.9), (0.6, 0.8), (1.5, 1.8)))

    def __post_init__(self):
        if not 0.0 <= self.static_on_ego_lane_probability <= 1.0:
            raise ValueError(
                f"world.road_users.static_on_ego_lane_probability={self.static_on_ego_lane_probability} "
                "must be in [0, 1]"
            )
        if self.cone_count < 1 or self.ego_wander_length <= 0:
            raise ValueError(
                f"world.road_users.cone_count={self.cone_count} must be >= 1 and "
                f"world.road_users.ego_wander_length={self.ego_wander_length} > 0 (m)"
            )
        for f in dataclasses.fields(self):  # every other number is a distance, speed, time or share: >= 0
            value, where = getattr(self, f.name), f"world.road_users.{f.name}"
            if isinstance(value, BoxSize):
                for axis in ("length", "width", "height"):
                    _check_range(f"{where}.{axis}", getattr(value, axis), "0 < low <= high (m)")
            elif isinstance(value, tuple):
                signed = f.name in SIGNED_ROAD_USER_RANGES
                _check_range(where, value, "low <= high" if signed else "0 <= low <= high")
            elif value < 0:
                raise ValueError(f"{where}={value} must be >= 0")


# RoadUserConfig ranges that may be negative (an offset to either side, log times before 0), and what a range
# may be, by the words its error gives.
SIGNED_ROAD_USER_RANGES = ("static_lateral_offset", "pedestrian_start_time", "jaywalker_start_time")
RANGE_RULES = {
    "low <= high": lambda low, high: low <= high,
    "0 <= low <= high": lambda low, high: 0 <= low <= high,
    "0 < low <= high (m)": lambda low, high: 0 < low <= high,
}


def _check_range(where: str, value: tuple[float, float], rule: str) -> None:
    if not RANGE_RULES[rule](*value):
        raise ValueError(f"{where}={list(value)} must be [low, high] with {rule}")


@dataclass(frozen=True)
class WorldConfig:
    map: MapConfig = field(default_factory=MapConfig)
    lights: LightConfig = field(default_factory=LightConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    road_users: RoadUserConfig = field(default_factory=RoadUserConfig)
    log: LogConfig = field(default_factory=LogConfig)
    reference_planner: ReferencePlannerConfig = field(default_factory=ReferencePlannerConfig)

    @classmethod
    def from_dict(cls, data: dict | None) -> WorldConfig:
        """Build from a plain (Hydra) mapping; unknown keys and empty ranges are errors that name them."""
        return from_dict(cls, data, "world")


# `world.map` keys that came after stores and runs were made (inline constants then), as `road_users` did.
LATER_MAP_KEYS = ("curve_lead_in", "crossing_position", "placement_heading", "placement_offset")


def legacy_fingerprint_form(world: WorldConfig | dict) -> dict:
    """The world as the data-store and training fingerprints take it: its nodes, without `road_users` and
    the LATER_MAP_KEYS of `map` while they hold their defaults. They came after stores and runs were made,
    and their defaults are what those were made with (inline constants then), so at the defaults their
    fingerprints stay; any other value enters them. `world` is a WorldConfig (the store) or the plain
    resolved `world` node (the training knobs)."""
    if isinstance(world, WorldConfig):
        nodes = {f.name: getattr(world, f.name) for f in dataclasses.fields(world)}
        users, map_cfg = world.road_users, world.map
        map_node = {f.name: getattr(map_cfg, f.name) for f in dataclasses.fields(map_cfg)}
    else:
        nodes = dict(world)
        users = nodes.get("road_users")
        users = None if users is None else from_dict(RoadUserConfig, users, "world.road_users")
        map_cfg = from_dict(MapConfig, nodes.get("map"), "world.map")
        map_node = dict(nodes.get("map") or {})
    if users == RoadUserConfig():
        del nodes["road_users"]
    if "map" in nodes:
        default = MapConfig()
        nodes["map"] = {
            key: value
            for key, value in map_node.items()
            if key not in LATER_MAP_KEYS or getattr(map_cfg, key) != getattr(default, key)
        }
    return nodes
