"""Kinematic bicycle model, rear-axle referenced, explicit Euler with first-order command lags (§1.6)."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.config import TrackerConfig
from flowr2a.sim.interpolation import wrap_angle
from flowr2a.sim.state import (
    AX,
    AY,
    HEADING,
    STEERING,
    STEERING_RATE,
    VX,
    VY,
    YAW_ACCEL,
    YAW_RATE,
    X,
    Y,
)


def bicycle_step(
    state: np.ndarray,
    accel_cmd: np.ndarray,
    steering_rate_cmd: np.ndarray,
    cfg: TrackerConfig,
    wheelbase: float,
    out: np.ndarray,
) -> None:
    """(11, P) state rows and (P,) commands -> `out` (11, P), one step later. Derivatives use the old state.

    State-major rows keep every field contiguous over the P trajectories (the hot loop of the simulator).
    """
    dt = cfg.dt
    accel = state[AX] + dt / (dt + cfg.accel_time_constant) * (accel_cmd - state[AX])
    steering = state[STEERING]
    steering_target = steering + dt * steering_rate_cmd
    steering_filtered = steering + dt / (dt + cfg.steering_time_constant) * (steering_target - steering)
    steering_rate = (steering_filtered - steering) / dt

    speed, heading = state[VX], state[HEADING]
    out[X] = state[X] + dt * speed * np.cos(heading)
    out[Y] = state[Y] + dt * speed * np.sin(heading)
    out[HEADING] = wrap_angle(heading + dt * speed * np.tan(steering) / wheelbase)
    out[VX] = speed + dt * accel
    out[VY] = 0.0
    out[AX] = accel
    out[AY] = 0.0
    out[STEERING] = np.clip(steering + dt * steering_rate, -cfg.max_steering_angle, cfg.max_steering_angle)
    out[STEERING_RATE] = steering_rate
    out[YAW_RATE] = out[VX] * np.tan(out[STEERING]) / wheelbase
    out[YAW_ACCEL] = (out[YAW_RATE] - state[YAW_RATE]) / dt
