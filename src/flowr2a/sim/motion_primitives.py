"""A generic, scene-independent set of ego trajectories: unicycle rollouts from the current speed.

Each primitive holds a constant longitudinal acceleration (the speed is clipped at 0, never reversing) and
follows a curvature profile over arc length: either a constant curvature or a lane-change-like S profile
(kappa(s) = K sin(2 pi s / L) for s <= L, straight after, which shifts the path sideways by about
K L^2 / (2 pi) and returns to the initial heading). The yaw rate is speed * curvature. Curvatures lie in [-0.15, 0.15] 1/m and, so that the set is not
mostly spins at speed, are scaled down to keep v0^2 |kappa| within MAX_LATERAL_ACCEL at the initial speed v0.

The set is a grid (accelerations x curvature profiles, always including "keep speed, go straight" when the
grid has an odd number of curvatures) followed by random draws, and it is deterministic in (speed, num, seed).
Poses are in the ego rear-axle frame at t0, at t0 + 0.1 s ... t0 + 4.0 s, as a NAVSIM agent outputs them.
"""

from __future__ import annotations

import math

import numpy as np

DT = 0.1
NUM_POSES = 40
ACCEL_RANGE = (-4.0, 2.5)  # m/s^2
MAX_CURVATURE = 0.15  # 1/m
MAX_LATERAL_ACCEL = 4.89  # m/s^2 (NAVSIM's comfort bound): caps the curvature at speed, v0^2 kappa <= this
LANE_CHANGE_OFFSET = 3.5  # m, lateral shift of the grid's lane changes
LANE_CHANGE_DURATION = 3.0  # s of travel at the initial speed the S profile is spread over
LANE_CHANGE_LENGTH = (15.0, 60.0)  # m, bounds on the S profile's arc length
SUBSTEPS = 10  # integration substeps per 0.1 s


def _accel_levels(n: int) -> np.ndarray:
    """n accelerations over ACCEL_RANGE, always containing 0 (the negative side gets its share of n)."""
    lo, hi = ACCEL_RANGE
    if n == 1:
        return np.zeros(1)
    n_neg = round((n - 1) * -lo / (hi - lo))
    n_neg = min(max(n_neg, 1), n - 1)
    n_pos = n - 1 - n_neg
    neg = np.linspace(lo, 0.0, n_neg + 1)[:-1]
    pos = np.linspace(0.0, hi, n_pos + 1)[1:]
    return np.concatenate([neg, [0.0], pos])


def _max_curvature(speed: float) -> float:
    return min(MAX_CURVATURE, MAX_LATERAL_ACCEL / max(speed, 1e-3) ** 2)


def _curvature_levels(n: int, max_curvature: float) -> np.ndarray:
    """n symmetric curvatures, denser near 0 (small curvatures matter most at speed)."""
    if n == 1:
        return np.zeros(1)
    u = np.linspace(-1.0, 1.0, n)
    return max_curvature * np.sign(u) * u**2


def _lane_change_length(speed: float) -> float:
    return float(np.clip(speed * LANE_CHANGE_DURATION, *LANE_CHANGE_LENGTH))


def _s_amplitude(offset: float, length: float, max_curvature: float) -> float:
    """Peak curvature of an S profile of arc length `length` that shifts the path by `offset` (signed)."""
    amp = 2.0 * math.pi * offset / length**2
    return float(np.clip(amp, -max_curvature, max_curvature))


def _rollout(
    speed: float, accel: np.ndarray, kappa: np.ndarray, s_amp: np.ndarray, s_len: np.ndarray
) -> np.ndarray:
    """(P,) parameters -> (P, 40, 3) poses. kappa: constant curvature; s_amp/s_len: S profile (amp 0: none)."""
    p = len(accel)
    dt = DT / SUBSTEPS
    x = np.zeros(p)
    y = np.zeros(p)
    h = np.zeros(p)
    v = np.full(p, speed)
    s = np.zeros(p)
    out = np.zeros((p, NUM_POSES, 3))
    for k in range(NUM_POSES * SUBSTEPS):
        v_next = np.maximum(v + accel * dt, 0.0)
        v_mid = 0.5 * (v + v_next)
        ds = v_mid * dt
        s_mid = s + 0.5 * ds
        in_s = s_mid < s_len
        curvature = kappa + np.where(in_s, s_amp * np.sin(2.0 * math.pi * s_mid / s_len), 0.0)
        h_mid = h + 0.5 * curvature * ds
        x = x + ds * np.cos(h_mid)
        y = y + ds * np.sin(h_mid)
        h = h + curvature * ds
        s = s + ds
        v = v_next
        if (k + 1) % SUBSTEPS == 0:
            i = (k + 1) // SUBSTEPS - 1
            out[:, i, 0], out[:, i, 1], out[:, i, 2] = x, y, h
    out[..., 2] = np.angle(np.exp(1j * out[..., 2]))  # wrap to (-pi, pi]
    return out


def motion_primitives(ego_speed: float, num: int, seed: int) -> np.ndarray:
    """(num, 40, 3) ego-frame poses at 0.1 s: the grid first, then `num // 3` (or the rest) random draws."""
    speed = float(ego_speed)
    if not math.isfinite(speed):
        raise ValueError(f"ego_speed must be finite, got {ego_speed}")
    if int(num) != num or num < 1:
        raise ValueError(f"num must be a positive integer, got {num}")
    num = int(num)
    speed = max(speed, 0.0)
    rng = np.random.default_rng(seed)

    # ---- grid: n_acc accelerations x (n_curv constant curvatures + 2 lane changes)
    grid_budget = num - num // 3
    n_acc = max(1, round(math.sqrt(grid_budget / 2.0)))
    n_prof = max(1, grid_budget // n_acc)
    n_lc = 2 if n_prof >= 4 else 0
    n_curv = n_prof - n_lc
    if n_curv % 2 == 0:  # odd, so that 0 curvature is in the grid
        n_curv -= 1
    length = _lane_change_length(speed)
    kappa_max = _max_curvature(speed)
    profiles = [(k, 0.0) for k in _curvature_levels(n_curv, kappa_max)]
    profiles += [(0.0, _s_amplitude(side * LANE_CHANGE_OFFSET, length, kappa_max)) for side in (1.0, -1.0)][
        :n_lc
    ]
    accel, kappa, s_amp, s_len = [], [], [], []
    for a in _accel_levels(n_acc):
        for k, amp in profiles:
            accel.append(a)
            kappa.append(k)
            s_amp.append(amp)
            s_len.append(length)

    # ---- random draws for the rest
    for _ in range(num - len(accel)):
        accel.append(rng.uniform(*ACCEL_RANGE))
        if rng.random() < 0.25:
            rand_len = float(np.clip(length * rng.uniform(0.7, 1.4), *LANE_CHANGE_LENGTH))
            offset = rng.choice([-1.0, 1.0]) * rng.uniform(2.5, 4.0)
            kappa.append(0.0)
            s_amp.append(_s_amplitude(offset, rand_len, kappa_max))
            s_len.append(rand_len)
        else:
            kappa.append(kappa_max * rng.uniform(-1.0, 1.0) ** 3)  # cubed: mostly gentle
            s_amp.append(0.0)
            s_len.append(length)

    return _rollout(speed, np.array(accel), np.array(kappa), np.array(s_amp), np.array(s_len))
