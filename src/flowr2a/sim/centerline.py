"""Distances and arclengths of points on the route centerline (EP progress, lane keeping)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from flowr2a.sim.ragged import ragged_ranges

NEIGHBOURS = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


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
        a, b = points[:-1], points[1:]
        count = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / max_segment).astype(np.int64))
        # (S,) each of the S pieces' original segment and its place within that segment
        segment, piece = ragged_ranges(np.zeros(len(a), dtype=np.int64), count)
        fraction = (piece / count[segment])[:, None]
        self.points = np.concatenate([a[segment] + (b - a)[segment] * fraction, points[-1:]])
        self.start, self.end = self.points[:-1], self.points[1:]
        self.delta = self.end - self.start  # (S, 2)
        self.length2 = self.delta[:, 0] ** 2 + self.delta[:, 1] ** 2
        self.length = np.sqrt(self.length2)
        self.cumulative = np.concatenate([[0.0], np.cumsum(self.length)])
        self.half_max = 0.5 * self.length.max()
        self.k = min(k, len(self.start))
        self.tree = cKDTree(0.5 * (self.start + self.end))

    def _to_segments(self, points: np.ndarray, segments: np.ndarray):
        """points (N, 2), segment ids (N, J) -> distances (N, J) and arclengths (N, J)."""
        # Components kept apart: reductions over an axis of length 2 are slow in numpy.
        rel_x = points[:, 0, None] - self.start[segments, 0]  # (N, J)
        rel_y = points[:, 1, None] - self.start[segments, 1]
        ab_x, ab_y = self.delta[segments, 0], self.delta[segments, 1]
        length2 = self.length2[segments]
        u = np.clip((rel_x * ab_x + rel_y * ab_y) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        off_x, off_y = rel_x - u * ab_x, rel_y - u * ab_y
        return np.sqrt(off_x**2 + off_y**2), self.cumulative[segments] + u * self.length[segments]

    def farther_than(self, points: np.ndarray, threshold: float) -> np.ndarray:
        """(N, 2) -> (N,) distance to the polyline > threshold, exactly, through a hash grid of segments.

        A segment within the threshold has its midpoint within radius = threshold + L/2 of the point, so
        with cells a little wider than that radius its midpoint lies in the point's cell or one of the
        eight around it: those segments are all the candidates, and a point with none is farther.
        """
        if threshold <= 0:
            raise ValueError(f"lane_keeping_deviation={threshold} must be > 0 m")
        cell = 1.001 * (threshold + self.half_max)  # the margin keeps float rounding off the cell bounds
        mid = 0.5 * (self.start + self.end)  # (S, 2)
        lo = np.array([points[:, 0].min(), points[:, 1].min()]) - 1.5 * cell  # every point at least a cell in
        shape = (
            np.floor((np.array([points[:, 0].max(), points[:, 1].max()]) - lo) / cell).astype(np.int64) + 2
        )
        point_cell = np.floor((points - lo) / cell).astype(np.int64)  # (N, 2), in [1, shape - 2]
        mid_cell = np.floor((mid - lo) / cell).astype(np.int64)
        inside = ((mid_cell >= 0) & (mid_cell < shape)).all(axis=1)
        segment = np.flatnonzero(inside)  # segments whose midpoint can be a candidate of some point
        key = mid_cell[inside, 1] * shape[0] + mid_cell[inside, 0]
        order = np.argsort(key, kind="stable")
        segment, key = segment[order], key[order]
        count = np.bincount(key, minlength=shape[0] * shape[1])  # midpoints per cell
        start = np.cumsum(count) - count
        # Points whose 3 x 3 block holds no midpoint at all are farther: only the others are tested.
        occupied = (count > 0).reshape(shape[1], shape[0])  # (rows y, columns x)
        block = np.zeros_like(occupied)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                block[1:-1, 1:-1] |= occupied[1 + dy : shape[1] - 1 + dy, 1 + dx : shape[0] - 1 + dx]
        candidates = np.flatnonzero(block[point_cell[:, 1], point_cell[:, 0]])
        within = np.zeros(len(points), dtype=bool)
        for dx, dy in NEIGHBOURS:  # the own cell first: a point found within leaves the search
            cells = (point_cell[candidates, 1] + dy) * shape[0] + point_cell[candidates, 0] + dx
            owner, slot = ragged_ranges(start[cells], count[cells])
            dist, _ = self._to_segments(points[candidates[owner]], segment[slot][:, None])  # (pairs, 1)
            within[candidates[owner[dist[:, 0] <= threshold]]] = True
            candidates = candidates[~within[candidates]]
        return ~within

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) -> distance (N,) to the polyline and arclength (N,) of the nearest point on it."""
        out_d, out_s = np.empty(len(points)), np.empty(len(points))
        todo = np.arange(len(points))
        for k in (self.k, 8 * self.k, len(self.start)):  # widen the candidate set only where it is unproven
            k = min(k, len(self.start))
            mid_dist, seg = self.tree.query(points[todo], k=k)
            seg, mid_dist = seg.reshape(len(todo), -1), mid_dist.reshape(len(todo), -1)
            dist, arc = self._to_segments(points[todo], seg)
            best = dist.argmin(1)
            rows = np.arange(len(todo))
            out_d[todo], out_s[todo] = dist[rows, best], arc[rows, best]
            proven = (mid_dist[:, -1] > dist[rows, best] + self.half_max) | (k == len(self.start))
            todo = todo[~proven]
            if not len(todo):
                break
        return out_d, out_s
