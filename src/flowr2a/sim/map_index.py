"""Exact point-in-polygon for millions of points against a scene's map, through a uniform grid.

Each cell knows, per polygon, whether it lies fully inside, fully outside, or on the boundary. A point
in a boundary cell starts from the cell centre's exact status and flips it once per polygon edge that
the segment centre -> point crosses; only the few edges that touch the cell can cross that segment, so
every query stays local. Containment is strict (NAVSIM / shapely `contains`) up to points lying exactly
on an edge, a measure-zero event for simulated trajectories.

Membership is returned as (N, W) uint64 bit sets, one bit per polygon (W = ceil(M / 64)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely


def _bit(index: int, words: int) -> np.ndarray:
    mask = np.zeros(words, dtype=np.uint64)
    mask[index // 64] = np.uint64(1) << np.uint64(index % 64)
    return mask


@dataclass
class MapIndex:
    origin: np.ndarray  # (2,) lower-left corner of the grid
    cell: float
    shape: tuple[int, int]  # (nx, ny)
    words: int
    inside: np.ndarray  # (nx * ny, W) uint64: polygons containing the whole cell
    boundary_cells: np.ndarray  # (B,) sorted cell ids with at least one boundary polygon
    boundary_row: np.ndarray  # (nx * ny,) int32 row into boundary_* for a boundary cell, -1 otherwise
    boundary_status: np.ndarray  # (B, W) uint64: polygons containing the centre of that boundary cell
    edge_start: np.ndarray  # (B + 1,) CSR offsets into the edge lists, per boundary cell
    edge_polygon: np.ndarray  # (E,) polygon of each listed edge
    edge_a: np.ndarray  # (E, 2)
    edge_b: np.ndarray  # (E, 2)
    polygons: list[np.ndarray]

    @classmethod
    def build(
        cls, polygons: list[np.ndarray], center: np.ndarray, radius: float, cell: float = 0.5
    ) -> MapIndex:
        """Index `polygons` over the square of half-size `radius` around `center`."""
        words = max(1, (len(polygons) + 63) // 64)
        origin = np.asarray(center, dtype=float) - radius
        n = int(np.ceil(2 * radius / cell))
        inside = np.zeros((n * n, words), dtype=np.uint64)
        cell_ids, edge_poly, edge_a, edge_b = [], [], [], []
        centres_x = origin[0] + (np.arange(n) + 0.5) * cell
        centres_y = origin[1] + (np.arange(n) + 0.5) * cell
        boundary_sets = []
        for index, ring in enumerate(polygons):
            a, b = ring, np.roll(ring, -1, axis=0)
            cells = _cells_touched(a, b, origin, cell, n)  # (E_i, cells) pairs as flat arrays
            edge_ids, touched = cells
            cell_ids.append(touched)
            edge_poly.append(np.full(len(touched), index))
            edge_a.append(a[edge_ids])
            edge_b.append(b[edge_ids])
            boundary = np.unique(touched)
            boundary_sets.append(boundary)
            inside_cells = _scanline_cells(ring, origin, cell, n)
            inside_cells = inside_cells[~np.isin(inside_cells, boundary)]
            inside[inside_cells] |= _bit(index, words)
        all_cells = np.concatenate(cell_ids)
        order = np.argsort(all_cells, kind="stable")
        all_cells = all_cells[order]
        boundary_cells, first = np.unique(all_cells, return_index=True)
        status = np.zeros((len(boundary_cells), words), dtype=np.uint64)
        for index, ring in enumerate(polygons):
            rows = np.searchsorted(boundary_cells, boundary_sets[index])
            poly = shapely.Polygon(ring)
            shapely.prepare(poly)
            ids = boundary_sets[index]
            contained = shapely.contains_xy(poly, centres_x[ids // n], centres_y[ids % n])
            status[rows[contained]] |= _bit(index, words)
        boundary_row = np.full(n * n, -1, dtype=np.int32)
        boundary_row[boundary_cells] = np.arange(len(boundary_cells), dtype=np.int32)
        return cls(
            origin=origin,
            cell=cell,
            shape=(n, n),
            words=words,
            inside=inside,
            boundary_cells=boundary_cells,
            boundary_row=boundary_row,
            boundary_status=status,
            edge_start=np.append(first, len(all_cells)),
            edge_polygon=np.concatenate(edge_poly)[order],
            edge_a=np.concatenate(edge_a)[order],
            edge_b=np.concatenate(edge_b)[order],
            polygons=[np.asarray(p) for p in polygons],
        )

    def query(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) points -> (N, W) uint64 membership bits."""
        n = self.shape[0]
        inv = 1.0 / self.cell
        sx = (points[:, 0] - self.origin[0]) * inv
        sy = (points[:, 1] - self.origin[1]) * inv
        on_grid = (sx >= 0) & (sy >= 0) & (sx < n) & (sy < n)
        # truncation is the floor on the grid; off-grid ids are replaced below
        cell_id = sx.astype(np.int64) * n + sy.astype(np.int64)
        cell_id[~on_grid] = 0
        out = self.inside[cell_id]
        out[~on_grid] = 0
        row = self.boundary_row[cell_id]
        in_boundary = on_grid & (row >= 0)
        if in_boundary.any():
            out[in_boundary] |= self._boundary_membership(
                points[in_boundary], cell_id[in_boundary], row[in_boundary]
            )
        if not on_grid.all():
            out[~on_grid] = self._exact(points[~on_grid])
        return out

    def _boundary_membership(self, points, cell_id, row) -> np.ndarray:
        n = self.shape[0]
        centre = self.origin + (np.stack([cell_id // n, cell_id % n], axis=1) + 0.5) * self.cell
        start, stop = self.edge_start[row], self.edge_start[row + 1]
        counts = stop - start
        owner = np.repeat(np.arange(len(points)), counts)  # (pairs,)
        edge = (
            np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(start, counts)
        )
        crosses = _segments_cross(centre[owner], points[owner], self.edge_a[edge], self.edge_b[edge])
        # Parity of crossings per (point, polygon), then flip the centre status where it is odd.
        key = owner[crosses] * len(self.polygons) + self.edge_polygon[edge[crosses]]
        key, count = np.unique(key, return_counts=True)
        point_idx, polygon_idx = np.divmod(key[count % 2 == 1], len(self.polygons))
        flips = np.zeros((len(points), self.words), dtype=np.uint64)
        for word in range(self.words):
            sel = polygon_idx // 64 == word
            np.bitwise_or.at(
                flips[:, word],
                point_idx[sel],
                np.left_shift(np.uint64(1), (polygon_idx[sel] % 64).astype(np.uint64)),
            )
        return self.boundary_status[row] ^ flips

    def _exact(self, points: np.ndarray) -> np.ndarray:
        """Slow path for points off the grid: shapely on each polygon."""
        out = np.zeros((len(points), self.words), dtype=np.uint64)
        for index, ring in enumerate(self.polygons):
            inside = shapely.contains_xy(shapely.Polygon(ring), points[:, 0], points[:, 1])
            out[inside] |= _bit(index, self.words)
        return out


def _scanline_cells(ring: np.ndarray, origin: np.ndarray, cell: float, n: int) -> np.ndarray:
    """Ids of the grid cells whose centre is inside the ring (even-odd rule along each cell row)."""
    a, b = ring, np.roll(ring, -1, axis=0)
    lo = max(0, int(np.floor((ring[:, 1].min() - origin[1]) / cell)))
    hi = min(n - 1, int(np.ceil((ring[:, 1].max() - origin[1]) / cell)))
    if hi < lo:
        return np.zeros(0, dtype=np.int64)
    rows = np.arange(lo, hi + 1)
    y = origin[1] + (rows + 0.5) * cell  # (R,)
    crosses = (a[None, :, 1] <= y[:, None]) != (b[None, :, 1] <= y[:, None])  # (R, E) half-open rule
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[None, :, 0] + (y[:, None] - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1]
        )
    x = np.sort(np.where(crosses, x, np.inf), axis=1)  # crossings first, in order, per row
    count = crosses.sum(1)
    ids = []
    for pair in range(int(count.max(initial=0)) // 2):
        has = count > 2 * pair + 1
        x0, x1 = x[has, 2 * pair], x[has, 2 * pair + 1]
        first = np.ceil((x0 - origin[0]) / cell - 0.5).astype(np.int64).clip(0, n)
        last = np.floor((x1 - origin[0]) / cell - 0.5).astype(np.int64).clip(-1, n - 1)
        length = np.maximum(last - first + 1, 0)
        row_of = np.repeat(rows[has], length)
        col = (
            np.repeat(first, length) + np.arange(length.sum()) - np.repeat(np.cumsum(length) - length, length)
        )
        ids.append(col * n + row_of)
    return np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64)


def _cells_touched(a: np.ndarray, b: np.ndarray, origin: np.ndarray, cell: float, n: int):
    """(edge ids, cell ids) of every grid cell that edge a->b may touch (conservative)."""
    length = np.linalg.norm(b - a, axis=1)
    pieces = np.maximum(1, np.ceil(length / (0.5 * cell)).astype(int))
    edge_ids = np.repeat(np.arange(len(a)), pieces)
    k = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    t0 = k / pieces[edge_ids]
    t1 = (k + 1) / pieces[edge_ids]
    p0 = a[edge_ids] + t0[:, None] * (b - a)[edge_ids]
    p1 = a[edge_ids] + t1[:, None] * (b - a)[edge_ids]
    lo = np.floor((np.minimum(p0, p1) - origin) / cell - 1e-9).astype(int)
    hi = np.floor((np.maximum(p0, p1) - origin) / cell + 1e-9).astype(int)
    out_e, out_c = [], []
    for dx in range(2):  # a piece shorter than half a cell spans at most 2 x 2 cells
        for dy in range(2):
            ix, iy = lo[:, 0] + dx, lo[:, 1] + dy
            ok = (ix <= hi[:, 0]) & (iy <= hi[:, 1]) & (ix >= 0) & (iy >= 0) & (ix < n) & (iy < n)
            out_e.append(edge_ids[ok])
            out_c.append(ix[ok] * n + iy[ok])
    edges, cells = np.concatenate(out_e), np.concatenate(out_c)
    unique = np.unique(np.stack([cells, edges], axis=1), axis=0)
    return unique[:, 1], unique[:, 0]


def _segments_cross(p, q, a, b) -> np.ndarray:
    """Proper crossing of segments p-q and a-b (touching and collinear cases count as no crossing)."""

    def orient(u, v, w):
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

    o1, o2 = orient(p, q, a), orient(p, q, b)
    o3, o4 = orient(a, b, p), orient(a, b, q)
    return ((o1 * o2) < 0) & ((o3 * o4) < 0)
