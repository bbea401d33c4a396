"""Planar polyline helpers used to build maps and move agents along lanes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def headings_of(points: np.ndarray) -> np.ndarray:
    """(n, 2) polyline -> (n,) tangent headings (forward differences, last repeated)."""
    delta = np.diff(points, axis=0)
    heading = np.arctan2(delta[:, 1], delta[:, 0])
    return np.concatenate([heading, heading[-1:]])


def normals_of(points: np.ndarray) -> np.ndarray:
    """(n, 2) unit left normals, averaged at interior vertices so that offsets stay parallel."""
    delta = np.diff(points, axis=0)
    tangent = delta / np.linalg.norm(delta, axis=1, keepdims=True)
    vertex_tangent = np.concatenate([tangent[:1], tangent[:-1] + tangent[1:], tangent[-1:]])
    vertex_tangent /= np.linalg.norm(vertex_tangent, axis=1, keepdims=True)
    return np.stack([-vertex_tangent[:, 1], vertex_tangent[:, 0]], axis=1)


def offset_polyline(points: np.ndarray, offset: float) -> np.ndarray:
    """Parallel polyline `offset` metres to the left (negative: right)."""
    return points + offset * normals_of(points)


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Re-sample a polyline at (about) equal arclength `spacing`, keeping both ends."""
    s = arclength(points)
    count = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    target = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(target, s, points[:, 0]), np.interp(target, s, points[:, 1])], axis=1)


def arclength(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def strip_polygon(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Ring of the area between two polylines of the same direction (left boundary, then right reversed)."""
    return np.concatenate([left, right[::-1]], axis=0)


def bezier(p0, p1, p2, p3, spacing: float = 1.0) -> np.ndarray:
    """Cubic Bezier from p0 to p3, sampled about every `spacing` metres."""
    ctrl = np.array([p0, p1, p2, p3], dtype=float)
    rough = np.linalg.norm(np.diff(ctrl, axis=0), axis=1).sum()
    u = np.linspace(0.0, 1.0, max(8, int(np.ceil(rough / spacing)) * 2))[:, None]
    pts = (
        (1 - u) ** 3 * ctrl[0]
        + 3 * (1 - u) ** 2 * u * ctrl[1]
        + 3 * (1 - u) * u**2 * ctrl[2]
        + u**3 * ctrl[3]
    )
    return resample(pts, spacing)


def rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


@dataclass
class Path:
    """A polyline parameterised by arclength: where agents drive (lane centerlines chained together)."""

    points: np.ndarray  # (n, 2)
    s: np.ndarray = field(init=False)
    heading: np.ndarray = field(init=False)

    def __post_init__(self):
        keep = np.concatenate([[True], np.linalg.norm(np.diff(self.points, axis=0), axis=1) > 1e-6])
        self.points = np.asarray(self.points, dtype=float)[keep]
        self.s = arclength(self.points)
        self.heading = np.unwrap(headings_of(self.points))

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def pose_at(self, s: np.ndarray, lateral: np.ndarray | float = 0.0) -> np.ndarray:
        """(..., 3) poses at arclengths `s` (extrapolated linearly past both ends), offset to the left."""
        s = np.asarray(s, dtype=float)
        seg = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        start, end = self.points[seg], self.points[seg + 1]
        frac = (s - self.s[seg]) / (self.s[seg + 1] - self.s[seg])
        xy = start + frac[..., None] * (end - start)
        heading = np.arctan2(end[..., 1] - start[..., 1], end[..., 0] - start[..., 0])
        normal = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
        xy = xy + np.asarray(lateral)[..., None] * normal
        return np.concatenate([xy, heading[..., None]], axis=-1)

    def curvature_at(self, s: np.ndarray) -> np.ndarray:
        ds = 1.0
        h0 = np.interp(np.asarray(s) - ds, self.s, self.heading)
        h1 = np.interp(np.asarray(s) + ds, self.s, self.heading)
        return (h1 - h0) / (2 * ds)

    def project(
        self, xy: np.ndarray, window: tuple[float, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) points -> arclength (N,) of the closest point and signed lateral offset (left +).

        `window` (s_min, s_max) restricts the search to that stretch of the path (much faster for agents
        that only look a few tens of metres ahead).
        """
        first, last = 0, len(self.points) - 1
        if window is not None:
            first = min(max(0, int(np.searchsorted(self.s, window[0])) - 1), len(self.points) - 2)
            last = min(len(self.points) - 1, max(first + 1, int(np.searchsorted(self.s, window[1])) + 1))
        start = self.points[first:last]
        seg = self.points[first + 1 : last + 1] - start  # (E, 2)
        seg_len2 = seg[:, 0] ** 2 + seg[:, 1] ** 2
        rel_x = xy[:, 0, None] - start[None, :, 0]  # (N, E), components kept apart (no small-axis sums)
        rel_y = xy[:, 1, None] - start[None, :, 1]
        u = np.clip((rel_x * seg[:, 0] + rel_y * seg[:, 1]) / seg_len2, 0.0, 1.0)
        off_x, off_y = rel_x - u * seg[:, 0], rel_y - u * seg[:, 1]
        dist2 = off_x**2 + off_y**2
        best = dist2.argmin(1)
        rows = np.arange(len(xy))
        s = self.s[first + best] + u[rows, best] * np.sqrt(seg_len2[best])
        cross = seg[best, 0] * rel_y[rows, best] - seg[best, 1] * rel_x[rows, best]
        return s, np.sign(cross) * np.sqrt(dist2[rows, best])
