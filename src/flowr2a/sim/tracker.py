"""nuPlan-style LQR tracker, batched over trajectories (navsim_scoring.md §1.4-§1.5).

Both profile fits are regularised least squares on a lower-triangular integration operator `L` (the first
unknown is the initial value, the rest are per-step increments integrated with dt).
"""

from __future__ import annotations

import numpy as np

from flowr2a.sim.config import TrackerConfig
from flowr2a.sim.interpolation import wrap_angle
from flowr2a.sim.state import HEADING, STEERING, VX, X, Y


def _integrator(num: int, dt: float) -> np.ndarray:
    """(num, num) L with value_k = z_0 + dt * sum_{i<k} z_{i+1}."""
    operator = np.zeros((num, num))
    operator[:, 0] = 1.0
    operator[:, 1:] = np.tril(np.full((num, num - 1), dt), k=-1)  # increment i reaches rows k > i
    return operator


def _first_difference(num: int) -> np.ndarray:
    """(num - 2, num) differences of the increments z_1..z_{num-1}; zero column for z_0."""
    diff = np.zeros((num - 2, num))
    rows = np.arange(num - 2)
    diff[rows, rows + 1] = -1.0
    diff[rows, rows + 2] = 1.0
    return diff


def solve_tridiagonal(diagonal: np.ndarray, off_diagonal: float, rhs: np.ndarray) -> np.ndarray:
    """Solve symmetric tridiagonal systems (P, M) with a constant off-diagonal (Thomas algorithm)."""
    num = diagonal.shape[1]
    c_prime = np.empty_like(diagonal)
    d_prime = np.empty_like(rhs)
    c_prime[:, 0] = off_diagonal / diagonal[:, 0]
    d_prime[:, 0] = rhs[:, 0] / diagonal[:, 0]
    for k in range(1, num):
        denom = diagonal[:, k] - off_diagonal * c_prime[:, k - 1]
        c_prime[:, k] = off_diagonal / denom
        d_prime[:, k] = (rhs[:, k] - off_diagonal * d_prime[:, k - 1]) / denom
    out = np.empty_like(rhs)
    out[:, -1] = d_prime[:, -1]
    for k in range(num - 2, -1, -1):
        out[:, k] = d_prime[:, k] - c_prime[:, k] * out[:, k + 1]
    return out


def fit_profiles(ref: np.ndarray, cfg: TrackerConfig) -> tuple[np.ndarray, np.ndarray]:
    """(P, 41, 3) reference poses -> velocity (P, 40) and curvature (P, 40) profiles."""
    dt, num = cfg.dt, ref.shape[1] - 1
    lower = _integrator(num, dt)  # (M, M)
    heading = ref[:, :-1, 2]  # (P, M)
    delta_xy = np.diff(ref[:, :, :2], axis=1)  # (P, M, 2)
    # |(cos h, sin h)| = 1, so the normal matrix of the velocity fit is the same for every trajectory.
    along = delta_xy[..., 0] * np.cos(heading) + delta_xy[..., 1] * np.sin(heading)  # (P, M)
    diff = _first_difference(num)
    normal_v = dt**2 * lower.T @ lower + cfg.jerk_penalty * diff.T @ diff  # (M, M)
    solve_v = np.linalg.solve(normal_v, dt * lower.T)  # (M, M)
    velocity = (along @ solve_v.T) @ lower.T  # (P, M)

    delta_heading = wrap_angle(np.diff(ref[:, :, 2], axis=1))  # (P, M)
    # Curvature fit in the variables kappa = L w: the increments are (kappa_j - kappa_{j-1}) / dt, so the
    # normal equations are tridiagonal -- the same minimiser as the dense (L, pinv) form, in O(P M).
    smooth = cfg.curvature_rate_penalty / dt**2
    diagonal = (dt * velocity) ** 2 + 2.0 * smooth  # (P, M)
    diagonal[:, 0] += cfg.initial_curvature_penalty - smooth
    diagonal[:, -1] -= smooth
    curvature = solve_tridiagonal(diagonal, -smooth, dt * velocity * delta_heading)
    return velocity, curvature


def lqr_commands(
    state: np.ndarray,
    ref_pose: np.ndarray,
    velocity_profile: np.ndarray,
    curvature_profile: np.ndarray,
    step: int,
    cfg: TrackerConfig,
    wheelbase: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration and steering-rate commands (P,) at `step` from the state (P, 11) and reference (P, 3)."""
    dt, horizon = cfg.dt, cfg.horizon
    last = velocity_profile.shape[1] - 1
    lookahead = min(step + horizon, last)
    v_ref = velocity_profile[:, lookahead]
    window = np.arange(step, step + horizon)
    curvature = curvature_profile[:, np.minimum(window, lookahead)]  # (P, N): pad with kappa[j*]
    speed = state[:, VX]

    gain = horizon * dt  # B of the one-step longitudinal problem
    accel = -(gain * cfg.q_longitudinal / (gain**2 * cfg.q_longitudinal + cfg.r_longitudinal)) * (
        speed - v_ref
    )

    x_r, y_r, h_r = ref_pose[:, 0], ref_pose[:, 1], ref_pose[:, 2]
    lateral = -(state[:, X] - x_r) * np.sin(h_r) + (state[:, Y] - y_r) * np.cos(h_r)
    heading_error = wrap_angle(state[:, HEADING] - h_r)
    steering = state[:, STEERING]
    # Compose the N linearised steps A_j = [[1, a_j, 0], [0, 1, b_j], [0, 0, 1]] (a_j = v_j dt, b_j = a_j / L,
    # v_j = v + j dt accel) in closed form: Phi stays unit upper triangular, and every entry of Phi, of the
    # input response Gamma and of the drift is a (prefix) sum over the horizon -- cumulative sums over
    # (P, N) arrays instead of N sequential 3x3 products.
    j = np.arange(horizon)
    v_j = speed[:, None] + (j * dt)[None] * accel[:, None]  # (P, N)
    a = v_j * dt
    b = a / wheelbase
    before = lambda x: np.cumsum(x, axis=1) - x
    phi01, phi12 = a.sum(1), b.sum(1)
    phi02 = (a * before(b)).sum(1)
    g1_steps = b * (j * dt)[None]  # b_j times Gamma_2 before step j
    g1 = g1_steps.sum(1)
    g0 = (a * before(g1_steps)).sum(1)
    g2 = horizon * dt
    kick = -v_j * curvature * dt  # (P, N) curvature drift of the heading error
    d1 = kick.sum(1)
    d0 = (a * before(kick)).sum(1)
    free0 = lateral + phi01 * heading_error + phi02 * steering + d0
    free1 = wrap_angle(heading_error + phi12 * steering + d1)
    free2 = wrap_angle(steering)
    q0, q1, q2 = cfg.q_lateral
    numerator = q0 * g0 * free0 + q1 * g1 * free1 + q2 * g2 * free2
    steering_rate = -numerator / (q0 * g0**2 + q1 * g1**2 + q2 * g2**2 + cfg.r_lateral)

    stopping = (v_ref <= cfg.stopping_velocity) & (speed <= cfg.stopping_velocity)
    accel = np.where(stopping, -cfg.stopping_proportional_gain * (speed - v_ref), accel)
    steering_rate = np.where(stopping, 0.0, steering_rate)
    return accel, steering_rate
