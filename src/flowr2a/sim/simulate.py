"""Ego-frame plans -> simulated ego states (P, 41, 11): interpolation, LQR tracker, kinematic bicycle."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.bicycle import bicycle_step
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.interpolation import reference_poses, validate_poses
from flowr2a.sim.state import AX, AY, HEADING, STATE_SIZE, VX, VY, X, Y
from flowr2a.sim.tracker import fit_profiles, lqr_commands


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
    velocity, curvature = fit_profiles(ref, cfg)  # (P, 40) each
    states = np.empty((len(poses), cfg.num_steps + 1, STATE_SIZE))
    states[:, 0] = initial_state(ego_state)
    for step in range(cfg.num_steps):
        accel, steering_rate = lqr_commands(
            states[:, step], ref[:, step], velocity, curvature, step, cfg, config.vehicle.wheelbase
        )
        states[:, step + 1] = bicycle_step(
            states[:, step], accel, steering_rate, cfg, config.vehicle.wheelbase
        )
    return states
