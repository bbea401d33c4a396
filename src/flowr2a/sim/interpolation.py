"""Agent poses -> 41 reference poses at 0.1 s (docs/scoring.md §1.2), batched over trajectories."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def validate_poses(poses: np.ndarray) -> np.ndarray:
    """Check an ego-frame trajectory set: (P, 8, 3) at 0.5 s or (P, 40, 3) at 0.1 s, finite."""
    poses = np.asarray(poses)
    if poses.dtype.kind not in "fiu":
        raise ValueError(f"trajectories must be numeric, got dtype {poses.dtype}")
    if poses.ndim == 2:
        raise ValueError(
            f"trajectories must be (P, T, 3) with T in (8, 40); got {poses.shape}: add a batch axis"
        )
    if poses.ndim != 3 or poses.shape[1] not in (8, 40) or poses.shape[2] != 3:
        raise ValueError(f"trajectories must be (P, T, 3) with T in (8, 40); got {poses.shape}")
    if poses.shape[0] == 0:
        raise ValueError("the trajectory set is empty (P = 0)")
    bad = ~np.isfinite(poses).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"trajectories {np.flatnonzero(bad)[:10].tolist()} contain NaN or infinite poses")
    return poses.astype(np.float64)


def reference_poses(
    ego_pose: np.ndarray, poses: np.ndarray, dt: float = 0.1, num_steps: int = 40
) -> np.ndarray:
    """(P, T, 3) ego-frame poses -> (P, num_steps + 1, 3) global poses on the 0.1 s grid.

    Knots: the initial pose at t0 followed by the T poses, equally spaced over the 4 s horizon. x and y are
    linear in time; the heading is unwrapped across the knots, interpolated, and wrapped back.
    """
    num_traj, num_knots, _ = poses.shape
    x0, y0, h0 = ego_pose
    c, s = np.cos(h0), np.sin(h0)
    knots = np.empty((num_traj, num_knots + 1, 3))
    knots[:, 0] = (x0, y0, h0)
    knots[:, 1:, 0] = x0 + c * poses[..., 0] - s * poses[..., 1]
    knots[:, 1:, 1] = y0 + s * poses[..., 0] + c * poses[..., 1]
    knots[:, 1:, 2] = h0 + poses[..., 2]
    knots[..., 2] = np.unwrap(knots[..., 2], axis=1)

    if num_knots == num_steps:  # knots on the simulation grid: interpolation reproduces them
        knots[..., 2] = wrap_angle(knots[..., 2])
        return knots
    horizon = dt * num_steps
    knot_times = np.linspace(0.0, horizon, num_knots + 1)
    times = np.clip(np.arange(num_steps + 1) * dt, 0.0, horizon)
    upper = np.clip(np.searchsorted(knot_times, times, side="right"), 1, num_knots)  # (S,)
    lower = upper - 1
    weight = (times - knot_times[lower]) / (knot_times[upper] - knot_times[lower])  # (S,)
    out = knots[:, lower] + weight[None, :, None] * (knots[:, upper] - knots[:, lower])  # (P, S, 3)
    out[..., 2] = wrap_angle(out[..., 2])
    return out
