"""nuPlan-style LQR tracker, batched over trajectories (navsim_scoring.md §1.4-§1.5).

Both profile fits are regularised least squares on a lower-triangular integration operator `L` (the first
unknown is the initial value, the rest are per-step increments integrated with dt).
"""

from __future__ import annotations

from functools import lru_cache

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


def jerk_matrix(num: int, navsim_quirk: bool) -> np.ndarray:
    """(num - 2, num) penalty rows over z = (v_0, a_0 .. a_{num-2}); zero column for v_0.

    True first differences a_{i+1} - a_i, or NAVSIM's banded matrix, whose second assignment overwrites
    the +1 band: -a_i in every row and +a_{num-2} in the last row only [QUIRK, batch_lqr_utils].
    """
    diff = np.zeros((num - 2, num))
    rows = np.arange(num - 2)
    diff[rows, rows + 1] = -1.0
    if navsim_quirk:
        diff[num - 3, num - 1] = 1.0
    else:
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
    diff = jerk_matrix(num, cfg.navsim_jerk_matrix)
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


@lru_cache(maxsize=4)
def _horizon_sums(n: int) -> dict:
    """Constant sums over the LQR horizon j = 0..n-1 (pairs i < j) used by the closed-form composition."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pair = i < j
    later = [(np.arange(n) > m) for m in range(n)]  # j > i, per i
    t = np.array([np.arange(n)[mask].sum() for mask in later], dtype=float)  # sum of j > i
    count = np.array([mask.sum() for mask in later], dtype=float)  # number of j > i
    idx = np.arange(n, dtype=float)
    return {
        "j": idx.sum(),
        "jj": (idx**2).sum(),
        "index": idx,
        "pairs": pair.sum(),
        "i+j": (i + j)[pair].sum(),
        "ij": (i * j)[pair].sum(),
        "i": i[pair].sum(),
        "i(i+j)": (i * (i + j))[pair].sum(),
        "iij": (i * i * j)[pair].sum(),
        # d0 = -dt^2 sum_i kappa_i (v + i d) sum_{j > i} (v + j d)
        "later": count,
        "later_mixed": t + idx * count,
        "later_ij": idx * t,
    }


def lqr_commands(
    state: np.ndarray,
    ref_pose: np.ndarray,
    velocity_profile: np.ndarray,
    curvature_profile: np.ndarray,
    step: int,
    cfg: TrackerConfig,
    wheelbase: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration and steering-rate commands (P,) at `step` from state rows (11, P) and reference (3, P)."""
    dt, horizon = cfg.dt, cfg.horizon
    last = velocity_profile.shape[1] - 1
    lookahead = min(step + horizon, last)
    v_ref = velocity_profile[:, lookahead]
    window = np.arange(step, step + horizon)
    curvature = curvature_profile[:, np.minimum(window, lookahead)]  # (P, N): pad with kappa[j*]
    speed = state[VX]

    gain = horizon * dt  # B of the one-step longitudinal problem
    accel = -(gain * cfg.q_longitudinal / (gain**2 * cfg.q_longitudinal + cfg.r_longitudinal)) * (
        speed - v_ref
    )

    x_r, y_r, h_r = ref_pose
    lateral = -(state[X] - x_r) * np.sin(h_r) + (state[Y] - y_r) * np.cos(h_r)
    heading_error = wrap_angle(state[HEADING] - h_r)
    steering = state[STEERING]
    # Compose the N linearised steps A_j = [[1, a_j, 0], [0, 1, b_j], [0, 0, 1]] (a_j = v_j dt, b_j = a_j / L,
    # v_j = v + j dt accel) in closed form: Phi stays unit upper triangular and every entry of Phi, of the
    # input response Gamma and of the drift is a sum over i < j of products of terms linear in j -- so each
    # is a quadratic form in (v, dt accel) with constant coefficients (see `_horizon_sums`).
    k = _horizon_sums(horizon)
    s, d = speed, dt * accel
    s2, sd, d2 = s * s, s * d, d * d
    phi01 = dt * (horizon * s + k["j"] * d)
    phi12 = phi01 / wheelbase
    phi02 = dt**2 / wheelbase * (k["pairs"] * s2 + k["i+j"] * sd + k["ij"] * d2)
    g1 = dt**2 / wheelbase * (k["j"] * s + k["jj"] * d)
    g0 = dt**3 / wheelbase * (k["i"] * s2 + k["i(i+j)"] * sd + k["iij"] * d2)
    g2 = horizon * dt
    d1 = -dt * (curvature.sum(1) * s + (curvature @ k["index"]) * d)
    d0 = -(dt**2) * (
        (curvature @ k["later"]) * s2 + (curvature @ k["later_mixed"]) * sd + (curvature @ k["later_ij"]) * d2
    )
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
