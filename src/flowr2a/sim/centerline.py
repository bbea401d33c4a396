"""Distances and arclengths of points on the route centerline (EP progress, lane keeping)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class Centerline:
    """A polyline split into short segments, with a KD-tree over segment midpoints for exact nearest queries.

    Splitting a segment does not change the polyline. The nearest segment's midpoint lies within d + L/2 of
    a point at distance d, so the k nearest midpoints contain it whenever the k-th midpoint is farther than
    the best candidate distance + L/2; other points fall back to the full search.
    """

    def __init__(self, points: np.ndarray, max_segment: float = 0.5, k: int = 8):
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[0] < 2 or points.shape[1] != 2:
            raise ValueError(f"the route centerline must be (K >= 2, 2); got {points.shape}")
        if not np.isfinite(points).all():
            raise ValueError("the route centerline contains NaN or infinite points")
        pieces = []
        for a, b in zip(points[:-1], points[1:]):
            count = max(1, int(np.ceil(np.linalg.norm(b - a) / max_segment)))
            pieces.append(a + (b - a) * (np.arange(count)[:, None] / count))
        pieces.append(points[-1:])
        self.points = np.concatenate(pieces)
        self.start, self.end = self.points[:-1], self.points[1:]
        self.length = np.linalg.norm(self.end - self.start, axis=1)
        self.cumulative = np.concatenate([[0.0], np.cumsum(self.length)])
        self.half_max = 0.5 * self.length.max()
        self.k = min(k, len(self.start))
        self.tree = cKDTree(0.5 * (self.start + self.end))

    def _to_segments(self, points: np.ndarray, segments: np.ndarray):
        """points (N, 2), segment ids (N, J) -> distances (N, J) and arclengths (N, J)."""
        a, b = self.start[segments], self.end[segments]
        ab = b - a
        length2 = (ab**2).sum(-1)
        u = np.clip(((points[:, None] - a) * ab).sum(-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        closest = a + u[..., None] * ab
        return np.linalg.norm(points[:, None] - closest, axis=-1), self.cumulative[segments] + u * self.length[segments]

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) -> distance (N,) to the polyline and arclength (N,) of the nearest point on it."""
        mid_dist, seg = self.tree.query(points, k=self.k)
        seg = seg.reshape(len(points), -1)
        mid_dist = mid_dist.reshape(len(points), -1)
        dist, arc = self._to_segments(points, seg)
        best = dist.argmin(1)
        rows = np.arange(len(points))
        out_d, out_s = dist[rows, best], arc[rows, best]
        unsure = mid_dist[:, -1] <= out_d + self.half_max
        if self.k < len(self.start) and unsure.any():
            for chunk in np.array_split(np.flatnonzero(unsure), max(1, int(unsure.sum()) // 2000)):
                all_seg = np.broadcast_to(np.arange(len(self.start)), (len(chunk), len(self.start)))
                d, s = self._to_segments(points[chunk], all_seg)
                j = d.argmin(1)
                out_d[chunk], out_s[chunk] = d[np.arange(len(chunk)), j], s[np.arange(len(chunk)), j]
        return out_d, out_s
