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
    `intersects` does. A half extent of 0 gives a segment (the front bumper). With delta = h2 - h1 every
    cross projection is |cos delta| or |sin delta|, which keeps this a handful of flops per pair.
    """
    dx, dy = c2[:, 0] - c1[:, 0], c2[:, 1] - c1[:, 1]
    cos1, sin1, cos2, sin2 = np.cos(h1), np.sin(h1), np.cos(h2), np.sin(h2)
    delta = h2 - h1
    ac, as_ = np.abs(np.cos(delta)), np.abs(np.sin(delta))
    a1, b1, a2, b2 = e1[:, 0], e1[:, 1], e2[:, 0], e2[:, 1]
    return (
        (np.abs(dx * cos1 + dy * sin1) <= a1 + a2 * ac + b2 * as_)
        & (np.abs(-dx * sin1 + dy * cos1) <= b1 + a2 * as_ + b2 * ac)
        & (np.abs(dx * cos2 + dy * sin2) <= a2 + a1 * ac + b1 * as_)
        & (np.abs(-dx * sin2 + dy * cos2) <= b2 + a1 * as_ + b1 * ac)
    )


def relative_angle(position: np.ndarray, forward: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Angle [rad] between a heading vector and the vector position -> target (NaN where they coincide)."""
    vector = target - position
    norm = np.linalg.norm(vector, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = (vector * forward).sum(-1) / norm
    return np.arccos(np.clip(cosine, -1.0, 1.0))
