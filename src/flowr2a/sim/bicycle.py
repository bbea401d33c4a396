"""Kinematic bicycle model, rear-axle referenced, explicit Euler with first-order command lags (§1.6)."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.config import TrackerConfig
from flowr2a.sim.interpolation import wrap_angle
from flowr2a.sim.state import (
    AX,
    AY,
    HEADING,
    STATE_SIZE,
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
) -> np.ndarray:
    """(P, 11) state and (P,) commands -> (P, 11) state one step later. Derivatives use the old state."""
    dt = cfg.dt
    accel = state[:, AX] + dt / (dt + cfg.accel_time_constant) * (accel_cmd - state[:, AX])
    steering = state[:, STEERING]
    steering_target = steering + dt * steering_rate_cmd
    steering_filtered = steering + dt / (dt + cfg.steering_time_constant) * (steering_target - steering)
    steering_rate = (steering_filtered - steering) / dt

    speed, heading = state[:, VX], state[:, HEADING]
    nxt = np.zeros((len(state), STATE_SIZE))
    nxt[:, X] = state[:, X] + dt * speed * np.cos(heading)
    nxt[:, Y] = state[:, Y] + dt * speed * np.sin(heading)
    nxt[:, HEADING] = wrap_angle(heading + dt * speed * np.tan(steering) / wheelbase)
    nxt[:, VX] = speed + dt * accel
    nxt[:, VY] = 0.0
    nxt[:, AX] = accel
    nxt[:, AY] = 0.0
    nxt[:, STEERING] = np.clip(steering + dt * steering_rate, -cfg.max_steering_angle, cfg.max_steering_angle)
    nxt[:, STEERING_RATE] = steering_rate
    nxt[:, YAW_RATE] = nxt[:, VX] * np.tan(nxt[:, STEERING]) / wheelbase
    nxt[:, YAW_ACCEL] = (nxt[:, YAW_RATE] - state[:, YAW_RATE]) / dt
    return nxt
