"""Vectorised rectangle geometry: ego footprints, separating-axis intersection tests, relative angles."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.config import VehicleConfig


def ego_points(states: np.ndarray, vehicle: VehicleConfig) -> dict[str, np.ndarray]:
    """Corners (..., 4, 2) in NAVSIM order FL, RL, RR, FR, centre and rear axle (..., 2), heading vector.

    All six points live in one (..., 6, 2) array ("all") so that map queries need no copy.
    """
    heading = states[..., 2]
    cos, sin = np.cos(heading), np.sin(heading)
    hl, hw = vehicle.half_length, 0.5 * vehicle.width
    out = np.empty((*heading.shape, 6, 2))
    out[..., 5, 0], out[..., 5, 1] = states[..., 0], states[..., 1]  # rear axle
    cx = states[..., 0] + vehicle.rear_axle_to_center * cos
    cy = states[..., 1] + vehicle.rear_axle_to_center * sin
    out[..., 4, 0], out[..., 4, 1] = cx, cy
    for i, (along, across) in enumerate(((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))):
        out[..., i, 0] = cx + along * cos - across * sin
        out[..., i, 1] = cy + along * sin + across * cos
    forward = np.stack([cos, sin], axis=-1)
    return {
        "all": out,
        "corners": out[..., :4, :],
        "centre": out[..., 4, :],
        "rear": out[..., 5, :],
        "forward": forward,
    }


def rectangles_intersect(c1, h1, e1, c2, h2, e2) -> np.ndarray:
    """Closed oriented rectangles (centre (N, 2), heading (N,), half extents (N, 2)) intersect?

    Separating axis theorem over the four edge normals; touching counts as intersecting, as shapely's
    `intersects` does. A half extent of 0 gives a segment (the front bumper).
    """
    return separated_axes_overlap(
        c2[:, 0] - c1[:, 0],
        c2[:, 1] - c1[:, 1],
        np.cos(h1),
        np.sin(h1),
        e1[:, 0],
        e1[:, 1],
        np.cos(h2),
        np.sin(h2),
        e2[:, 0],
        e2[:, 1],
    )


def separated_axes_overlap(dx, dy, cos1, sin1, a1, b1, cos2, sin2, a2, b2) -> np.ndarray:
    """The SAT core on precomputed headings: centre offset (dx, dy), unit axes, half extents (a, b).

    With delta = h2 - h1 every cross projection is |cos delta| or |sin delta|.
    """
    ac = np.abs(cos1 * cos2 + sin1 * sin2)
    as_ = np.abs(sin2 * cos1 - cos2 * sin1)
    return (
        (np.abs(dx * cos1 + dy * sin1) <= a1 + a2 * ac + b2 * as_)
        & (np.abs(-dx * sin1 + dy * cos1) <= b1 + a2 * as_ + b2 * ac)
        & (np.abs(dx * cos2 + dy * sin2) <= a2 + a1 * ac + b1 * as_)
        & (np.abs(-dx * sin2 + dy * cos2) <= b2 + a1 * as_ + b1 * ac)
    )


def relative_angle(position: np.ndarray, forward: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Angle [rad] between a heading vector and the vector position -> target (NaN where they coincide)."""
    vx, vy = target[..., 0] - position[..., 0], target[..., 1] - position[..., 1]  # components: no slow
    norm = np.sqrt(vx * vx + vy * vy)  # reductions over an axis of length 2
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = (vx * forward[..., 0] + vy * forward[..., 1]) / norm
    return np.arccos(np.clip(cosine, -1.0, 1.0))
