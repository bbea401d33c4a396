"""Exact point-in-polygon for many points against a scene's map, through a uniform grid over their extent.

Each cell knows which polygons contain its centre and which polygon edges touch it. The centres come
from one even-odd scanline per cell row over every polygon at once: each crossing of a row by a polygon
edge toggles that polygon's bit for every cell centre at or to the right of it, so a prefix XOR along the
row gives every centre's bit set. A point in a cell that no edge touches has its cell centre's
status; in a boundary cell it starts from that status and flips it once per edge that the segment
centre -> point crosses. Only the few edges that touch the cell can cross that segment, so every query
stays local. Containment is strict (NAVSIM / shapely `contains`) up to points lying exactly on an edge,
a measure-zero event for simulated trajectories.

The grid covers only the box it is built for (the extent of the points a call scores), so building it
costs the map inside that box, not the whole scene: a few milliseconds for a few thousand points. Points
outside the box take a slow exact path (shapely).

Membership is returned as (N, W) uint64 bit sets, one bit per polygon (W = ceil(M / 64)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from flowr2a.sim.ragged import ragged_ranges


def _bit(index: int, words: int) -> np.ndarray:
    mask = np.zeros(words, dtype=np.uint64)
    mask[index // 64] = np.uint64(1) << np.uint64(index % 64)
    return mask


@dataclass(frozen=True)
class Edges:
    """Every edge of a set of open rings: from `a` to `b`, with the index of its ring."""

    a: np.ndarray  # (E, 2)
    b: np.ndarray  # (E, 2)
    polygon: np.ndarray  # (E,) int64

    @classmethod
    def of_rings(cls, rings: list[np.ndarray]) -> Edges:
        a = np.concatenate(rings) if rings else np.zeros((0, 2))
        b = np.concatenate([np.roll(r, -1, axis=0) for r in rings]) if rings else np.zeros((0, 2))
        polygon = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
        return cls(np.asarray(a, dtype=float), np.asarray(b, dtype=float), polygon)

    def take(self, keep: np.ndarray) -> Edges:
        return Edges(self.a[keep], self.b[keep], self.polygon[keep])


@dataclass
class MapIndex:
    origin: np.ndarray  # (2,) lower-left corner of the grid
    cell: float
    shape: tuple[int, int]  # (nx, ny); cell id = iy * nx + ix (rows of constant y are contiguous)
    words: int
    centre_bits: np.ndarray  # (nx * ny, W) uint64: polygons containing each cell's centre
    boundary_row: np.ndarray  # (nx * ny,) int32 row into the edge lists for a boundary cell, -1 otherwise
    edge_start: np.ndarray  # (B + 1,) CSR offsets into the edge lists, per boundary cell
    edge_polygon: np.ndarray  # (L,) polygon of each listed edge
    edge_a: np.ndarray  # (L, 2)
    edge_b: np.ndarray  # (L, 2)
    polygons: list[np.ndarray]

    @classmethod
    def build(cls, polygons: list[np.ndarray], lo: np.ndarray, hi: np.ndarray, cell: float) -> MapIndex:
        """Index `polygons` over the box [lo, hi] with square cells of side `cell`."""
        words = max(1, (len(polygons) + 63) // 64)
        origin = np.asarray(lo, dtype=float)
        nx, ny = np.maximum(1, np.ceil((np.asarray(hi, dtype=float) - origin) / cell)).astype(int)
        edges = Edges.of_rings(polygons)
        centre_bits = _centre_bits(edges, len(polygons), origin, cell, (nx, ny))
        near = _overlapping(edges, origin - cell, origin + cell * (np.array([nx, ny]) + 1))
        touched_edges = edges.take(near)
        edge_ids, touched = _cells_touched(touched_edges.a, touched_edges.b, origin, cell, (nx, ny))
        boundary_cells, first = np.unique(touched, return_index=True)  # sorted by (cell, edge) already
        boundary_row = np.full(nx * ny, -1, dtype=np.int32)
        boundary_row[boundary_cells] = np.arange(len(boundary_cells), dtype=np.int32)
        return cls(
            origin=origin,
            cell=cell,
            shape=(int(nx), int(ny)),
            words=words,
            centre_bits=centre_bits,
            boundary_row=boundary_row,
            edge_start=np.append(first, len(touched)),
            edge_polygon=touched_edges.polygon[edge_ids],
            edge_a=touched_edges.a[edge_ids],
            edge_b=touched_edges.b[edge_ids],
            polygons=[np.asarray(p) for p in polygons],
        )

    def query(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) points -> (N, W) uint64 membership bits."""
        nx, ny = self.shape
        inv = 1.0 / self.cell
        sx = (points[:, 0] - self.origin[0]) * inv
        sy = (points[:, 1] - self.origin[1]) * inv
        on_grid = (sx >= 0) & (sy >= 0) & (sx < nx) & (sy < ny)
        # truncation is the floor on the grid; off-grid ids are replaced below
        cell_id = sy.astype(np.int64) * nx + sx.astype(np.int64)
        cell_id[~on_grid] = 0
        out = self.centre_bits[cell_id]
        row = self.boundary_row[cell_id]
        in_boundary = on_grid & (row >= 0)
        if in_boundary.any():
            out[in_boundary] ^= self._flips(points[in_boundary], cell_id[in_boundary], row[in_boundary])
        if not on_grid.all():
            out[~on_grid] = self._exact(points[~on_grid])
        return out

    def _flips(self, points, cell_id, row) -> np.ndarray:
        """(N, W) polygons whose boundary the segment cell centre -> point crosses an odd number of times."""
        nx = self.shape[0]
        centre = self.origin + (np.stack([cell_id % nx, cell_id // nx], axis=1) + 0.5) * self.cell
        start, stop = self.edge_start[row], self.edge_start[row + 1]
        owner, edge = ragged_ranges(start, stop - start)  # (pairs,) point, listed edge
        crosses = _segments_cross(centre[owner], points[owner], self.edge_a[edge], self.edge_b[edge])
        # Parity of crossings per (point, polygon): each crossing toggles its polygon's bit.
        point_idx, polygon_idx = owner[crosses], self.edge_polygon[edge[crosses]]
        flips = np.zeros((len(points), self.words), dtype=np.uint64)
        bits = np.left_shift(np.uint64(1), (polygon_idx % 64).astype(np.uint64))
        np.bitwise_xor.at(flips, (point_idx, polygon_idx // 64), bits)
        return flips

    def _exact(self, points: np.ndarray) -> np.ndarray:
        """Slow path for points off the grid: shapely on each polygon."""
        out = np.zeros((len(points), self.words), dtype=np.uint64)
        for index, ring in enumerate(self.polygons):
            inside = shapely.contains_xy(shapely.Polygon(ring), points[:, 0], points[:, 1])
            out[inside] |= _bit(index, self.words)
        return out


def _overlapping(edges: Edges, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(E,) edges whose bounding box meets the box [lo, hi]."""
    low, high = np.minimum(edges.a, edges.b), np.maximum(edges.a, edges.b)
    return ((high >= lo) & (low <= hi)).all(axis=1)


def _centre_bits(edges: Edges, count: int, origin: np.ndarray, cell: float, shape) -> np.ndarray:
    """(nx * ny, W) uint64: the rings containing each cell centre (even-odd rule along each cell row).

    A ring contains a centre iff an odd number of its edges cross the centre's row at or left of it. Each
    crossing flips its ring's bit from its column on, so XOR-ing the crossings into their columns and
    accumulating along the row gives every centre's bits in one pass.
    """
    nx, ny = shape
    words = max(1, (count + 63) // 64)
    right_of_grid = np.minimum(edges.a[:, 0], edges.b[:, 0]) > origin[0] + nx * cell
    edges = edges.take(~right_of_grid)  # their crossings lie right of every centre: they flip nothing
    row, x, polygon = _row_crossings(edges, origin[1], cell, ny)
    column = np.ceil((x - origin[0]) / cell - 0.5).astype(np.int64).clip(0, nx)  # first centre >= x
    toggles = np.zeros((ny, nx + 1, words), dtype=np.uint64)
    bit = np.left_shift(np.uint64(1), (polygon % 64).astype(np.uint64))
    np.bitwise_xor.at(toggles, (row, column, polygon // 64), bit)
    bits = np.bitwise_xor.accumulate(toggles, axis=1)[:, :nx]  # (ny, nx, W)
    return bits.reshape(ny * nx, words)


def _row_crossings(edges: Edges, y0: float, cell: float, ny: int):
    """(row, x, polygon) of every crossing of an edge with a row's centre line (half-open in y)."""
    y_lo = np.minimum(edges.a[:, 1], edges.b[:, 1])
    y_hi = np.maximum(edges.a[:, 1], edges.b[:, 1])
    # Candidate rows of each edge (one row of margin for rounding), then the exact half-open rule.
    first = np.clip(np.floor((y_lo - y0) / cell - 0.5).astype(np.int64), 0, ny)
    last = np.clip(np.ceil((y_hi - y0) / cell - 0.5).astype(np.int64), -1, ny - 1)
    edge, row = ragged_ranges(first, np.maximum(last - first + 1, 0))
    y = y0 + (row + 0.5) * cell
    a, b = edges.a[edge], edges.b[edge]
    crosses = (a[:, 1] <= y) != (b[:, 1] <= y)
    edge, row, y, a, b = edge[crosses], row[crosses], y[crosses], a[crosses], b[crosses]
    x = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return row, x, edges.polygon[edge]


def _cells_touched(a: np.ndarray, b: np.ndarray, origin: np.ndarray, cell: float, shape):
    """(edge ids, cell ids), sorted by cell then edge, of every grid cell that edge a->b may touch
    (conservative: each edge is cut in pieces spanning less than a cell along x and y, and each piece
    spans at most 2 x 2 cells)."""
    nx, ny = shape
    extent = np.maximum(np.abs(b[:, 0] - a[:, 0]), np.abs(b[:, 1] - a[:, 1]))
    pieces = np.maximum(1, np.ceil(extent / (0.9 * cell)).astype(np.int64))
    edge_ids, k = ragged_ranges(np.zeros(len(a), dtype=np.int64), pieces)
    t0 = k / pieces[edge_ids]
    t1 = (k + 1) / pieces[edge_ids]
    p0 = a[edge_ids] + t0[:, None] * (b - a)[edge_ids]
    p1 = a[edge_ids] + t1[:, None] * (b - a)[edge_ids]
    lo = np.floor((np.minimum(p0, p1) - origin) / cell - 1e-9).astype(np.int64)
    hi = np.floor((np.maximum(p0, p1) - origin) / cell + 1e-9).astype(np.int64)
    keys = []
    for dx in range(2):
        for dy in range(2):
            ix, iy = lo[:, 0] + dx, lo[:, 1] + dy
            ok = (ix <= hi[:, 0]) & (iy <= hi[:, 1]) & (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
            keys.append((iy[ok] * nx + ix[ok]) * len(a) + edge_ids[ok])
    unique = np.unique(np.concatenate(keys))
    return unique % max(len(a), 1), unique // max(len(a), 1)


def _segments_cross(p, q, a, b) -> np.ndarray:
    """Proper crossing of segments p-q and a-b (touching and collinear cases count as no crossing)."""

    def orient(u, v, w):
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

    o1, o2 = orient(p, q, a), orient(p, q, b)
    o3, o4 = orient(a, b, p), orient(a, b, q)
    return ((o1 * o2) < 0) & ((o3 * o4) < 0)
