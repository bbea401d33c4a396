"""nuPlan-style LQR tracker, batched over trajectories (docs/scoring.md §1.4-§1.5).

Both profile fits are regularised least squares on a lower-triangular integration operator `L` (the first
unknown is the initial value, the rest are per-step increments integrated with dt).
"""

from __future__ import annotations

from dataclasses import dataclass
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


def rowwise_matmul(rows: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(P, M) @ (M, K) -> (P, K) with every row computed on its own.

    BLAS blocks rows differently depending on how many share a call (and on its threads), so a matmul
    would make a trajectory's states depend, in the last bits, on the batch it is simulated in; einsum
    (without `optimize`) sums each output over M in its own loop, whatever P is.
    """
    return np.einsum("pm,mk->pk", rows, matrix)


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
    velocity = rowwise_matmul(along, (lower @ solve_v).T)  # (P, M): the fitted increments, integrated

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


@dataclass(frozen=True)
class TrackingTargets:
    """What the LQR needs at each step, for all steps at once (step-major rows, contiguous over P): the
    reference pose (with its heading's sine and cosine), the velocity at the lookahead step, and the drift
    terms of the lateral model over the horizon window [step, step + N), padded with the curvature at the
    lookahead step."""

    ref_x: np.ndarray  # (S + 1, P)
    ref_y: np.ndarray
    ref_heading: np.ndarray
    ref_sin: np.ndarray
    ref_cos: np.ndarray
    v_ref: np.ndarray  # (S, P)
    curvature_sum: np.ndarray  # (S, P) sum_i kappa_i
    curvature_index: np.ndarray  # (S, P) sum_i i kappa_i
    curvature_later: np.ndarray  # (S, P) sum_i kappa_i #{j > i}
    curvature_later_mixed: np.ndarray  # (S, P)
    curvature_later_ij: np.ndarray  # (S, P)

    @classmethod
    def of(cls, ref: np.ndarray, cfg: TrackerConfig) -> TrackingTargets:
        """ref: (P, S + 1, 3) global reference poses on the simulation grid."""
        velocity, curvature = fit_profiles(ref, cfg)  # (P, S) each
        steps, horizon = velocity.shape[1], cfg.horizon
        last = steps - 1
        lookahead = np.minimum(np.arange(steps) + horizon, last)  # (S,)
        window = np.minimum(np.arange(steps)[:, None] + np.arange(horizon)[None], lookahead[:, None])
        kappa = curvature[:, window]  # (P, S, N)
        k = _horizon_sums(horizon)

        def weighted(weights: np.ndarray) -> np.ndarray:  # (P, S, N) x (N,) -> (S, P), each row on its own
            return np.ascontiguousarray(np.einsum("psn,n->sp", kappa, weights))

        def rows(values: np.ndarray) -> np.ndarray:  # (P, T) -> (T, P)
            return np.ascontiguousarray(values.T)

        heading = rows(ref[:, :, 2])
        return cls(
            ref_x=rows(ref[:, :, 0]),
            ref_y=rows(ref[:, :, 1]),
            ref_heading=heading,
            ref_sin=np.sin(heading),
            ref_cos=np.cos(heading),
            v_ref=rows(velocity[:, lookahead]),
            curvature_sum=weighted(np.ones(horizon)),
            curvature_index=weighted(k["index"]),
            curvature_later=weighted(k["later"]),
            curvature_later_mixed=weighted(k["later_mixed"]),
            curvature_later_ij=weighted(k["later_ij"]),
        )


@lru_cache(maxsize=8)
def _lateral_coefficients(cfg: TrackerConfig, wheelbase: float) -> dict[str, float]:
    """The constant factors of the closed-form horizon composition (see `lqr_commands`)."""
    dt, n = cfg.dt, cfg.horizon
    k = _horizon_sums(n)
    gain = n * dt  # B of the one-step longitudinal problem
    return {
        "accel": -(gain * cfg.q_longitudinal / (gain**2 * cfg.q_longitudinal + cfg.r_longitudinal)),
        "phi01_s": dt * n,
        "phi01_d": dt * k["j"],
        "phi02_ss": dt**2 / wheelbase * k["pairs"],
        "phi02_sd": dt**2 / wheelbase * k["i+j"],
        "phi02_dd": dt**2 / wheelbase * k["ij"],
        "g1_s": dt**2 / wheelbase * k["j"],
        "g1_d": dt**2 / wheelbase * k["jj"],
        "g0_ss": dt**3 / wheelbase * k["i"],
        "g0_sd": dt**3 / wheelbase * k["i(i+j)"],
        "g0_dd": dt**3 / wheelbase * k["iij"],
        "g2": n * dt,
    }


def lqr_commands(
    state: np.ndarray, targets: TrackingTargets, step: int, cfg: TrackerConfig, wheelbase: float
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration and steering-rate commands (P,) at `step` from state rows (11, P)."""
    dt = cfg.dt
    c = _lateral_coefficients(cfg, wheelbase)
    v_ref = targets.v_ref[step]
    speed = state[VX]
    accel = c["accel"] * (speed - v_ref)

    sin_r, cos_r = targets.ref_sin[step], targets.ref_cos[step]
    lateral = -(state[X] - targets.ref_x[step]) * sin_r + (state[Y] - targets.ref_y[step]) * cos_r
    heading_error = wrap_angle(state[HEADING] - targets.ref_heading[step])
    steering = state[STEERING]
    # Compose the N linearised steps A_j = [[1, a_j, 0], [0, 1, b_j], [0, 0, 1]] (a_j = v_j dt, b_j = a_j / L,
    # v_j = v + j dt accel) in closed form: Phi stays unit upper triangular and every entry of Phi, of the
    # input response Gamma and of the drift is a sum over i < j of products of terms linear in j -- so each
    # is a quadratic form in (v, dt accel) with constant coefficients (see `_horizon_sums`).
    s, d = speed, dt * accel
    s2, sd, d2 = s * s, s * d, d * d
    phi01 = c["phi01_s"] * s + c["phi01_d"] * d
    phi12 = phi01 / wheelbase
    phi02 = c["phi02_ss"] * s2 + c["phi02_sd"] * sd + c["phi02_dd"] * d2
    g1 = c["g1_s"] * s + c["g1_d"] * d
    g0 = c["g0_ss"] * s2 + c["g0_sd"] * sd + c["g0_dd"] * d2
    g2 = c["g2"]
    d1 = -dt * (targets.curvature_sum[step] * s + targets.curvature_index[step] * d)
    d0 = -(dt**2) * (
        targets.curvature_later[step] * s2
        + targets.curvature_later_mixed[step] * sd
        + targets.curvature_later_ij[step] * d2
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
