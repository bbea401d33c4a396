"""Ego-frame plans -> simulated ego states (P, 41, 11): interpolation, LQR tracker, kinematic bicycle."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.bicycle import bicycle_step
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.interpolation import reference_poses, validate_poses
from flowr2a.sim.state import AX, AY, HEADING, STATE_SIZE, VX, VY, X, Y
from flowr2a.sim.tracker import TrackingTargets, lqr_commands


def initial_state(ego_state: np.ndarray) -> np.ndarray:
    """(7,) logged rear-axle state -> (11,) simulator state with zero steering, yaw rate and yaw accel."""
    state = np.zeros(STATE_SIZE)
    state[[X, Y, HEADING, VX, VY, AX, AY]] = ego_state
    return state


def simulate(ego_state: np.ndarray, poses: np.ndarray, config: ScorerConfig) -> np.ndarray:
    """(P, 8|40, 3) ego-frame poses -> (P, 41, 11) simulated global states."""
    poses = validate_poses(poses)
    cfg = config.tracker
    ref = reference_poses(ego_state[:3], poses, cfg.dt, cfg.num_steps)  # (P, 41, 3)
    targets = TrackingTargets.of(ref, cfg)  # step-major (41 | 40, P) LQR inputs
    rows = np.empty((cfg.num_steps + 1, STATE_SIZE, len(poses)))  # state-major: fields contiguous over P
    rows[0] = initial_state(ego_state)[:, None]
    for step in range(cfg.num_steps):
        accel, steering_rate = lqr_commands(rows[step], targets, step, cfg, config.vehicle.wheelbase)
        bicycle_step(rows[step], accel, steering_rate, cfg, config.vehicle.wheelbase, out=rows[step + 1])
    return np.ascontiguousarray(rows.transpose(2, 0, 1))  # (P, 41, 11)
