"""Comfort checks C (v1), HC (v2) and two-frame EC with Savitzky-Golay filters as NAVSIM (§3.7-§3.10).

`mode='interp'` Savitzky-Golay filtering is linear in the signal, so each (length, window, order, deriv)
filter is one matrix, made once by filtering the identity with SciPy and then applied as a matmul.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.signal import savgol_filter

from flowr2a.sim.config import ComfortBounds, ScorerConfig
from flowr2a.sim.state import AX, AY, HEADING, YAW_ACCEL, YAW_RATE


@lru_cache(maxsize=64)
def savgol_matrix(length: int, window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    window = min(window, length)
    return savgol_filter(np.eye(length), window, order, deriv=deriv, delta=delta, axis=0, mode="interp")


def _filter(signal: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 0.1) -> np.ndarray:
    """(N, T) -> (N, T) filtered along time."""
    # A strided view (one field of the state array) misses BLAS and runs 15x slower: copy it first.
    return np.ascontiguousarray(signal) @ savgol_matrix(signal.shape[1], window, order, deriv, delta).T


def _unwrap(heading: np.ndarray) -> np.ndarray:
    turns = np.zeros_like(heading)
    turns[:, 1:] = np.cumsum(np.round(np.diff(heading, axis=1) / (2 * np.pi)), axis=1)
    return heading - 2 * np.pi * turns


def _within(values: np.ndarray, low: float, high: float) -> np.ndarray:
    return ((values > low) & (values < high)).all(axis=1)


def comfort_checks(
    states: np.ndarray, bounds: ComfortBounds, rear_axle_to_center: float, v1: bool, dt: float = 0.1
) -> np.ndarray:
    """(N, T, 11) states -> (N,) all six comfort checks pass (v1: C; v2 on history + sim: HC)."""
    length = states.shape[1]
    d = bounds.decimals
    accel_window = length if v1 else bounds.accel_window
    if v1:
        lon = states[..., AX]
    else:  # NAVSIM shifts the acceleration to the box centre: d (omega^2 + alpha) lands on x only
        lon = states[..., AX] + rear_axle_to_center * (states[..., YAW_RATE] ** 2 + states[..., YAW_ACCEL])
    lat = states[..., AY]
    lon_acc = np.round(_filter(lon, accel_window, bounds.accel_poly_order), d)
    lat_acc = np.round(_filter(lat, accel_window, bounds.accel_poly_order), d)
    jerk_window = length if v1 else bounds.jerk_window
    magnitude = np.round(
        _filter(np.hypot(states[..., AX], states[..., AY]), bounds.accel_window, bounds.accel_poly_order), d
    )
    jerk = np.round(_filter(magnitude, jerk_window, bounds.jerk_poly_order, 1, dt), d)
    lon_smooth = np.round(_filter(lon, bounds.accel_window, bounds.accel_poly_order), d)
    lon_jerk = np.round(_filter(lon_smooth, jerk_window, bounds.jerk_poly_order, 1, dt), d)
    heading = _unwrap(states[..., HEADING])
    yaw_accel = np.round(_filter(heading, bounds.yaw_window, bounds.yaw_accel_poly_order, 2, dt), d)
    yaw_rate = np.round(_filter(heading, bounds.yaw_window, bounds.yaw_rate_poly_order, 1, dt), d)
    return (
        _within(lon_acc, bounds.min_lon_accel, bounds.max_lon_accel)
        & _within(lat_acc, -bounds.max_abs_lat_accel, bounds.max_abs_lat_accel)
        & _within(jerk, -bounds.max_abs_jerk, bounds.max_abs_jerk)
        & _within(lon_jerk, -bounds.max_abs_lon_jerk, bounds.max_abs_lon_jerk)
        & _within(yaw_accel, -bounds.max_abs_yaw_accel, bounds.max_abs_yaw_accel)
        & _within(yaw_rate, -bounds.max_abs_yaw_rate, bounds.max_abs_yaw_rate)
    )


def history_states(ego_history: np.ndarray, dt: float = 0.1) -> np.ndarray:
    """(4, 7) logged 2 Hz states -> (14, 11) states at t0-1.5 ... t0-0.2 (NAVSIM drops the last sample)."""
    knots = np.linspace(-1.5, 0.0, len(ego_history))
    times = -1.5 + dt * np.arange(14)
    out = np.zeros((len(times), 11))
    columns = [0, 1, 2, 3, 4, 5, 6]
    values = ego_history.copy()
    values[:, 2] = np.unwrap(values[:, 2])
    for c in columns:
        out[:, c] = np.interp(times, knots, values[:, c])
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


def history_comfort(states: np.ndarray, ego_history: np.ndarray, config: ScorerConfig) -> np.ndarray:
    history = history_states(ego_history, config.tracker.dt)
    padded = np.concatenate([np.broadcast_to(history, (len(states), *history.shape)), states], axis=1)
    return comfort_checks(
        padded, config.comfort, config.vehicle.rear_axle_to_center, v1=False, dt=config.tracker.dt
    )


def extended_comfort(states: np.ndarray, previous: np.ndarray, config: ScorerConfig) -> np.ndarray:
    """(N,) EC from the overlap of this frame's states and the previous frame's (0.5 s earlier)."""
    b, dt = config.comfort, config.tracker.dt
    shift = b.ec_frame_shift
    overlap = states.shape[1] - shift
    current, earlier = states[:, :overlap], previous[:, shift:]

    def features(x):
        magnitude = np.round(
            _filter(np.hypot(x[..., AX], x[..., AY]), b.accel_window, b.accel_poly_order), b.decimals
        )
        jerk = np.round(_filter(magnitude, b.jerk_window, b.jerk_poly_order, 1, dt), b.decimals)
        heading = _unwrap(x[..., HEADING])
        yaw_rate = np.round(_filter(heading, b.yaw_window, b.yaw_rate_poly_order, 1, dt), b.decimals)
        yaw_accel = np.round(_filter(heading, b.yaw_window, b.ec_yaw_accel_poly_order, 2, dt), b.decimals)
        return magnitude, jerk, yaw_rate, yaw_accel

    limits = (b.ec_max_accel_rms, b.ec_max_jerk_rms, b.ec_max_yaw_rate_rms, b.ec_max_yaw_accel_rms)
    ok = np.ones(len(states), dtype=bool)
    for now, before, limit in zip(features(current), features(earlier), limits):
        ok &= np.sqrt(np.mean((now - before) ** 2, axis=1)) <= limit
    return ok
