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
        return np.linalg.norm(points[:, None] - closest, axis=-1), self.cumulative[
            segments
        ] + u * self.length[segments]

    def farther_than(self, points: np.ndarray, threshold: float) -> np.ndarray:
        """(N, 2) -> (N,) distance to the polyline > threshold, exactly, without the full search.

        The k nearest midpoints decide it: a candidate within the threshold proves "no"; a nearest midpoint
        beyond threshold + L/2 proves "yes"; otherwise, if the k-th midpoint lies beyond threshold + L/2,
        every segment that could be within the threshold is a candidate.
        """
        mid_dist, seg = self.tree.query(points, k=self.k)
        seg, mid_dist = seg.reshape(len(points), -1), mid_dist.reshape(len(points), -1)
        far = mid_dist[:, 0] > threshold + self.half_max
        out = far.copy()
        rest = np.flatnonzero(~far)
        if len(rest):
            dist, _ = self._to_segments(points[rest], seg[rest])
            out[rest] = dist.min(1) > threshold
            unsure = rest[(dist.min(1) > threshold) & (mid_dist[rest, -1] <= threshold + self.half_max)]
            if len(unsure) and self.k < len(self.start):
                out[unsure] = self.nearest(points[unsure])[0] > threshold
        return out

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


class DeviationGrid:
    """Exact "farther than `threshold` from the centerline" for many points, through a grid.

    A cell whose centre lies more than threshold + half a diagonal away (or closer than threshold - half a
    diagonal) decides every point in it; the thin band in between is resolved exactly by the centerline.
    Only cells near the line get a distance at all: everything else is far by construction.
    """

    def __init__(self, centerline: Centerline, threshold: float, cell: float = 0.25):
        if threshold <= 0:
            raise ValueError(f"lane_keeping_deviation={threshold} must be > 0 m")
        self.centerline, self.threshold, self.cell = centerline, threshold, cell
        half_diagonal = cell * np.sqrt(0.5)
        # Unmarked cells must lie beyond threshold + half a diagonal: the stencil around each densified
        # vertex (spacing <= 2 * half_max) reaches `band` up to a cell's rounding.
        band = threshold + half_diagonal + 1.5 * cell + centerline.half_max + 0.25
        pts = centerline.points
        self.origin = pts.min(0) - band - cell
        self.shape = np.ceil((pts.max(0) + band + cell - self.origin) / cell).astype(int) + 1
        reach = int(np.ceil(band / cell))
        offsets = np.stack(
            np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1)), -1
        ).reshape(-1, 2)
        base = np.floor((pts - self.origin) / cell).astype(int)
        marked = np.zeros(tuple(self.shape), dtype=bool)
        for dx, dy in offsets:  # the grid spans the line plus the band, so no index leaves it
            marked[base[:, 0] + dx, base[:, 1] + dy] = True
        cells = np.argwhere(marked)
        distance, _ = centerline.nearest(self.origin + (cells + 0.5) * cell)
        # 0: far, 1: near, 2: decide per point.
        self.state = np.zeros(tuple(self.shape), dtype=np.int8)
        self.state[cells[:, 0], cells[:, 1]] = np.where(
            distance < threshold - half_diagonal, 1, np.where(distance > threshold + half_diagonal, 0, 2)
        )

    def farther_than(self, points: np.ndarray) -> np.ndarray:
        ij = np.floor((points - self.origin) / self.cell).astype(np.int64)
        on_grid = ((ij >= 0) & (ij < self.shape)).all(1)
        state = np.zeros(len(points), dtype=np.int8)
        state[on_grid] = self.state[ij[on_grid, 0], ij[on_grid, 1]]
        out = state == 0
        unsure = np.flatnonzero(state == 2)
        if len(unsure):
            out[unsure] = self.centerline.farther_than(points[unsure], self.threshold)
        return out
