"""Vectorised rectangle geometry: ego footprints, separating-axis intersection tests, relative angles."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.config import VehicleConfig


def ego_points(states: np.ndarray, vehicle: VehicleConfig) -> dict[str, np.ndarray]:
    """Rear axle (..., 2), centre (..., 2) and corners (..., 4, 2) in NAVSIM order FL, RL, RR, FR."""
    heading = states[..., 2]
    forward = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    left = np.stack([-forward[..., 1], forward[..., 0]], axis=-1)
    rear = states[..., :2]
    centre = rear + vehicle.rear_axle_to_center * forward
    hl, hw = vehicle.half_length, 0.5 * vehicle.width
    corners = np.stack(
        [centre + hl * forward + hw * left, centre - hl * forward + hw * left,
         centre - hl * forward - hw * left, centre + hl * forward - hw * left], axis=-2)
    return {"rear": rear, "centre": centre, "corners": corners, "forward": forward}


def rectangles_intersect(c1, h1, e1, c2, h2, e2) -> np.ndarray:
    """Closed oriented rectangles (centre (N, 2), heading (N,), half extents (N, 2)) intersect?

    Separating axis theorem over the four edge normals; touching counts as intersecting, as shapely's
    `intersects` does. A half extent of 0 gives a segment (the front bumper).
    """
    d = c2 - c1
    u1 = np.stack([np.cos(h1), np.sin(h1)], -1)
    v1 = np.stack([-u1[:, 1], u1[:, 0]], -1)
    u2 = np.stack([np.cos(h2), np.sin(h2)], -1)
    v2 = np.stack([-u2[:, 1], u2[:, 0]], -1)
    overlap = np.ones(len(d), dtype=bool)
    for axis in (u1, v1, u2, v2):
        r1 = e1[:, 0] * np.abs((u1 * axis).sum(-1)) + e1[:, 1] * np.abs((v1 * axis).sum(-1))
        r2 = e2[:, 0] * np.abs((u2 * axis).sum(-1)) + e2[:, 1] * np.abs((v2 * axis).sum(-1))
        overlap &= np.abs((d * axis).sum(-1)) <= r1 + r2
    return overlap


def relative_angle(position: np.ndarray, forward: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Angle [rad] between a heading vector and the vector position -> target (NaN where they coincide)."""
    vector = target - position
    norm = np.linalg.norm(vector, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = (vector * forward).sum(-1) / norm
    return np.arccos(np.clip(cosine, -1.0, 1.0))
