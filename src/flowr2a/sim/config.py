"""Every constant of the NAVSIM PDM simulation and scoring (docs/scoring.md), as one dataclass.

The defaults are NAVSIM's; `conf/sim/navsim.yaml` mirrors them so that a user can ablate any of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from flowr2a.config_utils import from_dict


@dataclass(frozen=True)
class VehicleConfig:
    """nuPlan's Chrysler Pacifica, rear-axle referenced (§2.1)."""

    width: float = 2.297
    front_length: float = 4.049  # rear axle -> front bumper
    rear_length: float = 1.127  # rear axle -> rear bumper
    wheelbase: float = 3.089

    @property
    def half_length(self) -> float:
        return 0.5 * (self.front_length + self.rear_length)

    @property
    def rear_axle_to_center(self) -> float:
        return self.half_length - self.rear_length


@dataclass(frozen=True)
class TrackerConfig:
    """LQR tracker and kinematic bicycle (§1.4-§1.6)."""

    dt: float = 0.1
    num_steps: int = 40
    q_longitudinal: float = 10.0
    r_longitudinal: float = 1.0
    q_lateral: tuple[float, float, float] = (1.0, 10.0, 0.0)
    r_lateral: float = 1.0
    horizon: int = 10
    jerk_penalty: float = 1e-4
    # NAVSIM's velocity fit penalises -a_i (and a_{M-2} - a_{M-3} in its last row) instead of true first
    # differences: its banded-matrix helper overwrites the +1 band [QUIRK]. False: textbook differences.
    navsim_jerk_matrix: bool = True
    curvature_rate_penalty: float = 1e-2
    initial_curvature_penalty: float = 1e-10
    stopping_proportional_gain: float = 0.5
    stopping_velocity: float = 0.2
    accel_time_constant: float = 0.2
    steering_time_constant: float = 0.05
    max_steering_angle: float = 1.0471975511965976  # pi / 3


@dataclass(frozen=True)
class ComfortBounds:
    """Savitzky-Golay comfort checks (§3.7); bounds are strict."""

    min_lon_accel: float = -4.05
    max_lon_accel: float = 2.40
    max_abs_lat_accel: float = 4.89
    max_abs_jerk: float = 8.37
    max_abs_lon_jerk: float = 4.13
    max_abs_yaw_accel: float = 1.93
    max_abs_yaw_rate: float = 0.95
    accel_window: int = 8
    accel_poly_order: int = 2
    jerk_window: int = 15
    jerk_poly_order: int = 2
    yaw_window: int = 5  # NAVSIM never passes its window on to the yaw filters [QUIRK]
    yaw_rate_poly_order: int = 2
    yaw_accel_poly_order: int = 3
    decimals: int = 8
    # Two-frame extended comfort (§3.10): RMS thresholds, non-strict.
    ec_max_accel_rms: float = 0.7
    ec_max_jerk_rms: float = 0.5
    ec_max_yaw_rate_rms: float = 0.1
    ec_max_yaw_accel_rms: float = 0.1
    ec_yaw_accel_poly_order: int = 2
    ec_frame_shift: int = 5  # 0.5 s between consecutive frames at 0.1 s


@dataclass(frozen=True)
class ScorerConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    comfort: ComfortBounds = field(default_factory=ComfortBounds)
    stopped_speed_threshold: float = 5e-2  # NC: ego / track "stopped"
    ttc_stopped_speed_threshold: float = 5e-3  # TTC: ego speed below which a step is skipped
    behind_angle_deg: float = 150.0
    ahead_angle_deg: float = 30.0
    ttc_horizon: float = 1.0  # s, projections at arange(0, horizon / dt, 3) steps
    ttc_projection_stride: int = 3
    ttc_time_horizon: float = 1.5  # s, the per-timestep `ttc_time` array's cap (FlowR2A)
    ddc_horizon: float = 1.0
    ddc_compliance_threshold: float = 2.0
    ddc_violation_threshold: float = 6.0
    progress_distance_threshold: float = 5.0
    lane_keeping_deviation: float = 0.5
    lane_keeping_horizon: float = 2.0
    # "pairwise": each trajectory against the reference planner (official evaluation);
    # "batch": one normaliser over the reference and the whole scored set (GTRS vocabulary labels).
    ep_normalisation: str = "pairwise"
    pdms_weights: tuple[float, float, float] = (5.0, 5.0, 2.0)  # EP, TTC, C
    epdms_weights: tuple[float, float, float, float, float] = (5.0, 5.0, 2.0, 2.0, 2.0)  # EP, TTC, LK, HC, EC
    human_filter: bool = True

    def __post_init__(self):
        if self.ep_normalisation not in ("pairwise", "batch"):
            raise ValueError(f"ep_normalisation={self.ep_normalisation!r}; allowed: 'pairwise', 'batch'")
        if (self.tracker.dt, self.tracker.num_steps) != (0.1, 40):
            raise ValueError(
                f"sim.tracker dt={self.tracker.dt}, num_steps={self.tracker.num_steps}: the scorer is built for "
                "NAVSIM's 41 states at 0.1 s (dt=0.1, num_steps=40)"
            )
        if self.ttc_projection_stride < 1:
            raise ValueError(f"sim.ttc_projection_stride={self.ttc_projection_stride} must be >= 1")
        for name in ("ttc_horizon", "ttc_time_horizon"):
            if getattr(self, name) <= 0:
                raise ValueError(f"sim.{name}={getattr(self, name)} must be > 0 s (0 is always projected)")

    @classmethod
    def from_dict(cls, data: dict | None) -> ScorerConfig:
        """Build from a plain (Hydra) mapping, e.g. `conf/sim/navsim.yaml`; unknown keys are errors."""
        return from_dict(cls, data, "sim")

    @property
    def ttc_offsets(self) -> tuple[int, ...]:
        """Projection offsets in steps: arange(0, horizon / dt, stride), always holding 0."""
        return tuple(range(0, max(1, round(self.ttc_horizon / self.tracker.dt)), self.ttc_projection_stride))

    @property
    def ttc_time_offsets(self) -> tuple[int, ...]:
        return tuple(
            range(0, max(1, round(self.ttc_time_horizon / self.tracker.dt)), self.ttc_projection_stride)
        )
