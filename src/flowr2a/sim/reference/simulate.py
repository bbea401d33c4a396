"""Reference (slow, per-step) NAVSIM simulation of ONE ego-frame trajectory: docs/scoring.md §1.

This is a test oracle. It is written for readability, with plain Python loops over time steps, and it is
deliberately independent of the fast batched simulator in `flowr2a.sim`.

Pipeline (§1.2 - §1.6):
    ego-frame poses -> global poses (SE(2) about the t0 rear axle)
    -> 41 reference poses at 0.1 s (piecewise linear in time, knots = initial state + poses)
    -> velocity profile and curvature profile fits (regularised least squares, np.linalg.pinv)
    -> 40 LQR + kinematic-bicycle steps from the logged initial state.

State vector (11 columns, rear axle): x, y, heading, v_x, v_y, a_x, a_y, steering, steering rate,
yaw rate, yaw acceleration.
"""

from __future__ import annotations

import math

import numpy as np

from flowr2a.sim.config import ScorerConfig

# Column indices of the 11-wide simulated state.
X, Y, HEADING, VX, VY, AX, AY, STEERING, STEERING_RATE, YAW_RATE, YAW_ACCEL = range(11)
STATE_SIZE = 11


def wrap_angle(angle):
    """Wrap angles to (-pi, pi]."""
    two_pi = 2.0 * math.pi
    return angle - two_pi * np.ceil((angle - math.pi) / two_pi)


def validate_poses(poses, config: ScorerConfig, name: str = "poses") -> np.ndarray:
    """Check one (N, 3) ego-frame trajectory; N must cover the 4 s horizon at 0.5 s or 0.1 s."""
    arr = np.asarray(poses, dtype=np.float64)
    n_steps = config.tracker.num_steps
    allowed = (n_steps // 5, n_steps)  # 8 poses at 0.5 s or 40 poses at 0.1 s
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] not in allowed:
        raise ValueError(
            f"{name} has shape {arr.shape}; expected ({allowed[0]}, 3) at 0.5 s or ({allowed[1]}, 3) at 0.1 s"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def initial_state(scene) -> np.ndarray:
    """(11,) the logged ego state at t0 (§1.3): pose, body-frame velocity and acceleration, zero steering."""
    ego = np.asarray(scene.ego_state, dtype=np.float64)
    state = np.zeros(STATE_SIZE)
    state[X], state[Y], state[HEADING] = ego[0], ego[1], ego[2]
    state[VX], state[VY] = ego[3], ego[4]
    state[AX], state[AY] = ego[5], ego[6]
    # steering angle, steering rate, yaw rate and yaw acceleration stay 0
    return state


def reference_poses(scene, poses: np.ndarray, config: ScorerConfig) -> np.ndarray:
    """(41, 3) global reference poses at t0 + 0.1 k (§1.2)."""
    dt = config.tracker.dt
    n_steps = config.tracker.num_steps
    horizon = dt * n_steps
    n_poses = poses.shape[0]

    # 1. SE(2) transform about the initial rear-axle pose.
    x0, y0, h0 = (float(v) for v in scene.ego_state[:3])
    c0, s0 = math.cos(h0), math.sin(h0)
    knots = np.zeros((n_poses + 1, 3))
    knots[0] = (x0, y0, h0)
    for k in range(n_poses):
        px, py, ph = poses[k]
        knots[k + 1, 0] = x0 + px * c0 - py * s0
        knots[k + 1, 1] = y0 + px * s0 + py * c0
        knots[k + 1, 2] = h0 + ph

    # 2. Knot times: t0, then the poses evenly over the horizon.
    interval = horizon / n_poses
    knot_times = np.arange(n_poses + 1) * interval
    sample_times = np.clip(np.arange(n_steps + 1) * dt, 0.0, horizon)

    # 3. Linear interpolation; headings unwrapped, interpolated, wrapped back.
    ref = np.zeros((n_steps + 1, 3))
    ref[:, 0] = np.interp(sample_times, knot_times, knots[:, 0])
    ref[:, 1] = np.interp(sample_times, knot_times, knots[:, 1])
    unwrapped = np.unwrap(knots[:, 2])
    ref[:, 2] = wrap_angle(np.interp(sample_times, knot_times, unwrapped))
    return ref


def _cumulative_matrix(size: int, dt: float) -> np.ndarray:
    """Matrix L with (L z)_k = z_0 + dt * sum_{i<k} z_{1+i} for k = 0..size-1."""
    mat = np.zeros((size, size))
    for k in range(size):
        mat[k, 0] = 1.0
        for i in range(k):
            mat[k, 1 + i] = dt
    return mat


def fit_profiles(ref: np.ndarray, config: ScorerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and curvature profiles (40 values each) from the 41 reference poses (§1.4)."""
    tracker = config.tracker
    dt = tracker.dt
    m = ref.shape[0] - 1  # 40 displacements

    disp = np.diff(ref[:, :2], axis=0)  # (M, 2)
    headings = ref[:m, 2]
    dheading = wrap_angle(np.diff(ref[:, 2]))  # (M,)

    # --- velocity / acceleration: z = (v_0, a_0 .. a_{M-2}) ---
    cum = _cumulative_matrix(m, dt)  # v = cum @ z
    a_mat = np.zeros((2 * m, m))
    target = np.zeros(2 * m)
    for k in range(m):
        a_mat[2 * k] = dt * math.cos(headings[k]) * cum[k]
        a_mat[2 * k + 1] = dt * math.sin(headings[k]) * cum[k]
        target[2 * k] = disp[k, 0]
        target[2 * k + 1] = disp[k, 1]
    diff_op = np.zeros((m - 2, m))  # "jerk" rows over the accelerations
    for i in range(m - 2):
        diff_op[i, 1 + i] = -1.0
        if not tracker.navsim_jerk_matrix:
            diff_op[i, 2 + i] = 1.0
    if tracker.navsim_jerk_matrix:  # NAVSIM's banded matrix keeps only the last +1 [QUIRK]
        diff_op[m - 3, m - 1] = 1.0
    lhs = a_mat.T @ a_mat + tracker.jerk_penalty * diff_op.T @ diff_op
    z = np.linalg.pinv(lhs) @ a_mat.T @ target
    velocity = cum @ z  # (M,)

    # --- curvature / curvature rate: w = (kappa_0, kappa_dot_0 .. kappa_dot_{M-2}) ---
    c_mat = np.zeros((m, m))
    for k in range(m):
        c_mat[k] = dt * velocity[k] * cum[k]
    reg = np.diag([tracker.initial_curvature_penalty] + [tracker.curvature_rate_penalty] * (m - 1))
    w = np.linalg.pinv(c_mat.T @ c_mat + reg) @ c_mat.T @ dheading
    curvature = cum @ w  # (M,)
    return velocity, curvature


def lqr_command(
    state: np.ndarray,
    ref_pose: np.ndarray,
    step: int,
    velocity: np.ndarray,
    curvature: np.ndarray,
    config: ScorerConfig,
) -> tuple[float, float]:
    """(acceleration command, steering-rate command) at step `step` (§1.5)."""
    tracker = config.tracker
    dt = tracker.dt
    horizon = tracker.horizon
    wheelbase = config.vehicle.wheelbase
    last = len(velocity) - 1  # 39

    x, y, h = state[X], state[Y], state[HEADING]
    steer = state[STEERING]
    speed = state[VX]
    xr, yr, hr = ref_pose

    lateral_error = -(x - xr) * math.sin(hr) + (y - yr) * math.cos(hr)
    heading_error = float(wrap_angle(h - hr))

    lookahead = min(step + horizon, last)
    v_ref = velocity[lookahead]
    window = list(curvature[step:lookahead])
    while len(window) < horizon:
        window.append(curvature[lookahead])

    # Stopping controller.
    if v_ref <= tracker.stopping_velocity and speed <= tracker.stopping_velocity:
        accel_cmd = -tracker.stopping_proportional_gain * (speed - v_ref)
        return accel_cmd, 0.0

    # Longitudinal: one input held over the horizon, v_N = v + (N dt) a.
    b_lon = horizon * dt
    q_lon, r_lon = tracker.q_longitudinal, tracker.r_longitudinal
    accel_cmd = -(b_lon * q_lon / (b_lon * b_lon * q_lon + r_lon)) * (speed - v_ref)

    # Lateral: xi = (e, e_h, delta), input = steering rate held over the horizon.
    phi = np.eye(3)
    gamma = np.zeros(3)
    drift = np.zeros(3)
    b_vec = np.array([0.0, 0.0, dt])
    for j in range(horizon):
        v_j = speed + j * dt * accel_cmd
        a_j = np.array(
            [
                [1.0, v_j * dt, 0.0],
                [0.0, 1.0, v_j * dt / wheelbase],
                [0.0, 0.0, 1.0],
            ]
        )
        c_j = np.array([0.0, -v_j * window[j] * dt, 0.0])
        phi = a_j @ phi
        gamma = a_j @ gamma + b_vec
        drift = a_j @ drift + c_j
    xi0 = np.array([lateral_error, heading_error, steer])
    xi_free = phi @ xi0 + drift
    xi_free[1] = wrap_angle(xi_free[1])
    xi_free[2] = wrap_angle(xi_free[2])
    q_lat = np.diag(tracker.q_lateral)
    steer_rate_cmd = -float(gamma @ q_lat @ xi_free) / float(gamma @ q_lat @ gamma + tracker.r_lateral)
    return accel_cmd, steer_rate_cmd


def bicycle_step(
    state: np.ndarray, accel_cmd: float, steer_rate_cmd: float, config: ScorerConfig
) -> np.ndarray:
    """One explicit-Euler step of the kinematic bicycle with command lags (§1.6)."""
    tracker = config.tracker
    dt = tracker.dt
    wheelbase = config.vehicle.wheelbase

    x, y, h = state[X], state[Y], state[HEADING]
    v, a, steer, yaw_rate = state[VX], state[AX], state[STEERING], state[YAW_RATE]

    accel = a + dt / (dt + tracker.accel_time_constant) * (accel_cmd - a)
    steer_target = steer + dt * steer_rate_cmd
    steer_filtered = steer + dt / (dt + tracker.steering_time_constant) * (steer_target - steer)
    steer_rate = (steer_filtered - steer) / dt

    new = np.zeros(STATE_SIZE)
    new[X] = x + dt * v * math.cos(h)
    new[Y] = y + dt * v * math.sin(h)
    new[HEADING] = wrap_angle(h + dt * v * math.tan(steer) / wheelbase)
    new[VX] = v + dt * accel
    new[VY] = 0.0
    new[AX] = accel
    new[AY] = 0.0
    new[STEERING] = min(max(steer + dt * steer_rate, -tracker.max_steering_angle), tracker.max_steering_angle)
    new[STEERING_RATE] = steer_rate
    new[YAW_RATE] = new[VX] * math.tan(new[STEERING]) / wheelbase
    new[YAW_ACCEL] = (new[YAW_RATE] - yaw_rate) / dt
    return new


def simulate_reference(scene, poses, config: ScorerConfig | None = None) -> np.ndarray:
    """Simulate ONE ego-frame trajectory ((8, 3) at 0.5 s or (40, 3) at 0.1 s) -> (41, 11) states."""
    if config is None:
        config = ScorerConfig()
    poses = validate_poses(poses, config)
    n_steps = config.tracker.num_steps

    ref = reference_poses(scene, poses, config)
    velocity, curvature = fit_profiles(ref, config)

    states = np.zeros((n_steps + 1, STATE_SIZE))
    states[0] = initial_state(scene)
    for i in range(n_steps):
        accel_cmd, steer_rate_cmd = lqr_command(states[i], ref[i], i, velocity, curvature, config)
        states[i + 1] = bicycle_step(states[i], accel_cmd, steer_rate_cmd, config)
    return states
