"""World configuration: map shapes, traffic, lights, the expert driver and how logs are cut into scenes.

`conf/world/*.yaml` holds the same fields; `WorldConfig.from_dict` builds one from a Hydra node.
"""

from __future__ import annotations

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
    """PDM-Closed-style planner whose plan normalises EP (navsim_scoring.md §5); stored in every scene."""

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
class WorldConfig:
    map: MapConfig = field(default_factory=MapConfig)
    lights: LightConfig = field(default_factory=LightConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    log: LogConfig = field(default_factory=LogConfig)
    reference_planner: ReferencePlannerConfig = field(default_factory=ReferencePlannerConfig)

    @classmethod
    def from_dict(cls, data: dict | None) -> WorldConfig:
        """Build from a plain (Hydra) mapping; unknown keys and empty ranges are errors that name them."""
        return from_dict(cls, data, "world")
