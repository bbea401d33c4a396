"""Every path agent's path in one padded table, so that a simulation step treats all agents at once.

Row a holds path a, point by point, padded to the longest path; indices are kept inside each path's own
range, so padding is never read as a path. Each method evaluates the same float operations, in the same
order and on the same operands, as the `Path` method it stands for (see there for the maths), so the log
simulation is bit-identical to the agent at a time version (tests/test_world.py pins this).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flowr2a.world.geometry import Path

# Neither changes a result, only speed. Chords: segments per chord of the coarse distance bound (16 keeps a
# chord within about 1 m of a curved path, and few chords per window). Blocks: (pair, segment) elements
# per block of `PathWindows.project` (large temporaries are fresh memory whose page faults cost more here
# than the extra numpy calls).
CHORD_SEGMENTS = 16
PROJECT_BLOCK_ELEMENTS = 4096


class PathPoints(NamedTuple):
    """Point k of a path and segment k from it to point k + 1 (seg_* are 0, seg_len2 and seg_ds 1 past the
    last segment, so that padding never divides by zero). The first six are what Path.project reads."""

    x: np.ndarray
    y: np.ndarray
    seg_x: np.ndarray  # segment vector points[k + 1] - points[k]
    seg_y: np.ndarray
    seg_len2: np.ndarray  # squared segment length
    s: np.ndarray  # arclength
    heading: np.ndarray  # unwrapped vertex heading (Path.heading, what curvature_at interpolates)
    seg_ds: np.ndarray  # s[k + 1] - s[k]
    seg_heading: np.ndarray  # heading of the segment (what Path.pose_at returns)
    normal_x: np.ndarray  # unit left normal of the segment
    normal_y: np.ndarray
    heading_slope: np.ndarray  # (heading[k + 1] - heading[k]) / (s[k + 1] - s[k]), np.interp's slope


PROJECT_FIELDS = 6  # x, y, seg_x, seg_y, seg_len2, s lead PathPoints: a window takes them without a copy


def path_points(path: Path) -> PathPoints:
    """(n,) PathPoints of one path, each field computed as the Path method that reads it computes it."""
    delta = path.points[1:] - path.points[:-1]  # (n - 1, 2)
    seg_heading = np.arctan2(delta[:, 1], delta[:, 0])

    def per_segment(values, pad):
        return np.concatenate([values, [pad]])

    return PathPoints(
        x=path.points[:, 0],
        y=path.points[:, 1],
        s=path.s,
        heading=path.heading,
        seg_x=per_segment(delta[:, 0], 0.0),
        seg_y=per_segment(delta[:, 1], 0.0),
        seg_len2=per_segment(delta[:, 0] ** 2 + delta[:, 1] ** 2, 1.0),
        seg_ds=per_segment(path.s[1:] - path.s[:-1], 1.0),
        seg_heading=per_segment(seg_heading, 0.0),
        normal_x=per_segment(-np.sin(seg_heading), 0.0),
        normal_y=per_segment(np.cos(seg_heading), 0.0),
        heading_slope=per_segment((path.heading[1:] - path.heading[:-1]) / (path.s[1:] - path.s[:-1]), 0.0),
    )


@dataclass(frozen=True)
class PathSet:
    """A paths in one table; row a is path a, padded to the longest (n points)."""

    count: np.ndarray  # (A,) points of each path
    table: np.ndarray  # (F, A, n) the PathPoints fields of every path, padded
    # Every (row, arclength) as one complex number, row by row: numpy orders complex numbers by real part
    # (the row), then imaginary part (the arclength), so one np.searchsorted serves all rows.
    row_and_s: np.ndarray  # (sum of count,)
    row_offset: np.ndarray  # (A,) where each row starts in row_and_s
    # Coarse distance bound: the segments of chord m (segments m B ... m B + B - 1, B = CHORD_SEGMENTS)
    # lie within `slack` of the segment from (start_x, start_y) along (chord_x, chord_y).
    chords: np.ndarray  # (6, A, M) start_x, start_y, chord_x, chord_y, chord_len2, slack

    @classmethod
    def of(cls, paths: list[Path]) -> PathSet:
        count = np.array([len(p.s) for p in paths], dtype=int)
        width = max(2, int(count.max(initial=2)))
        chord_count = -(-(width - 1) // CHORD_SEGMENTS)  # ceil
        table = np.zeros((len(PathPoints._fields), len(paths), width))
        for name in ("seg_len2", "seg_ds"):  # as past each path's last segment
            table[PathPoints._fields.index(name)] = 1.0
        chords = np.zeros((6, len(paths), chord_count))
        chords[4] = 1.0  # squared length of padding chords: no 0 / 0
        for a, path in enumerate(paths):
            table[:, a, : count[a]] = path_points(path)
            chord = _chords(path.points)  # (6, m)
            chords[:, a, : chord.shape[1]] = chord
        row_and_s = np.empty(count.sum(), dtype=complex)
        row_and_s.real = np.repeat(np.arange(len(paths)), count)
        row_and_s.imag = np.concatenate([p.s for p in paths]) if paths else []
        row_offset = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(int)
        return cls(count, table, row_and_s, row_offset, chords)

    def __len__(self) -> int:
        return len(self.count)

    def at(self, rows: np.ndarray, k: np.ndarray) -> PathPoints:
        """Point (and segment) k of paths rows (broadcast shapes), every field in one gather."""
        return PathPoints(*self.table[:, rows, k])

    def _rank(self, rows: np.ndarray, x: np.ndarray, side: str) -> np.ndarray:
        """np.searchsorted(path.s, x, side) on paths `rows` (x: rows.shape, or rows.shape + (K,))."""
        rows = rows.reshape(rows.shape + (1,) * (x.ndim - rows.ndim))
        key = np.empty(x.shape, dtype=complex)
        key.real, key.imag = rows, x
        return np.searchsorted(self.row_and_s, key, side) - self.row_offset[rows]

    def segment_at(self, rows: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Segment index Path.pose_at uses at arclengths s of paths `rows` (s: rows.shape, or rows.shape
        + (K,)): the segment holding s, or the first or last one past either end."""
        last = (self.count[rows] - 2).reshape(rows.shape + (1,) * (s.ndim - rows.ndim))
        return np.clip(self._rank(rows, s, "right") - 1, 0, last)

    def pose_at(self, s: np.ndarray, lateral: np.ndarray) -> np.ndarray:
        """(A, K, 3) poses of every path at its own arclength s (A,), offset lateral (A, K) to the left."""
        rows = np.arange(len(self))
        p = self.at(rows, self.segment_at(rows, s))  # (A,) fields
        frac = (s - p.s) / p.seg_ds
        x, y = (p.x + frac * p.seg_x)[:, None], (p.y + frac * p.seg_y)[:, None]  # (A, 1)
        x, y = x + lateral * p.normal_x[:, None], y + lateral * p.normal_y[:, None]  # (A, K)
        return np.stack([x, y, np.broadcast_to(p.seg_heading[:, None], x.shape)], axis=-1)

    def heading_at(self, rows: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Path heading (Path.pose_at(s)[..., 2]) of paths `rows` at arclengths s, both (P,)."""
        return self.at(rows, self.segment_at(rows, s)).seg_heading

    def curvature_at(self, s: np.ndarray) -> np.ndarray:
        """(A, K) Path.curvature_at of every path at its own arclengths s (A, K)."""
        ds = 1.0
        h0, h1 = np.split(self._interp_heading(np.concatenate([s - ds, s + ds], axis=1)), 2, axis=1)
        return (h1 - h0) / (2 * ds)

    def _interp_heading(self, x: np.ndarray) -> np.ndarray:
        """(A, K) np.interp(x[a], path.s, path.heading) for every path a, branch for branch as numpy's C
        loop: held at the end values past both ends, exact on a vertex, else slope * (x - s_j) + h_j."""
        rows = np.arange(len(self))[:, None]  # (A, 1)
        j = self._rank(rows[:, 0], x, "right") - 1  # (A, K), -1 ... n - 1
        last = self.count[:, None] - 1
        p = self.at(rows, np.clip(j, 0, last - 1))  # (A, K) fields of the segment whose slope applies
        inside = np.where(p.s == x, p.heading, p.heading_slope * (x - p.s) + p.heading)
        ends = self.at(rows, np.concatenate([np.zeros_like(last), last], axis=1)).heading  # (A, 2)
        return np.where(j < 0, ends[:, :1], np.where(j >= last, ends[:, 1:], inside))

    def window(self, s_min: np.ndarray, s_max: np.ndarray) -> PathWindows:
        """The stretch of each path that Path.project(xy, (s_min, s_max)) searches, s_min and s_max (A,)."""
        rows = np.arange(len(self))
        rank_min, rank_max = self._rank(rows, np.stack([s_min, s_max], axis=1), "left").T  # (A,) each
        first = np.minimum(np.maximum(0, rank_min - 1), self.count - 2)
        last = np.minimum(self.count - 1, np.maximum(first + 1, rank_max + 1))
        segments, in_window = _row_ranges(self.table[:PROJECT_FIELDS], first, last - first)  # (6, A, E)
        first_chord, last_chord = first // CHORD_SEGMENTS, (last - 1) // CHORD_SEGMENTS
        chords, in_chords = _row_ranges(self.chords, first_chord, last_chord + 1 - first_chord)  # (6, A, C)
        chords[5] = np.where(in_chords, chords[5], -np.inf)  # padding bounds nothing
        return PathWindows(segments, in_window, chords)


def _row_ranges(table: np.ndarray, first: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """table (F, A, W) columns first[a] ... first[a] + size[a] - 1 of each row a, padded to the largest
    size with columns of the row (F, A, E), and (A, E) False on the padding."""
    offsets = np.arange(size.max(initial=1))  # (E,)
    width = table.shape[2]
    flat = np.arange(len(first))[:, None] * width + np.minimum(first[:, None] + offsets, width - 1)  # (A, E)
    return np.take(table.reshape(len(table), -1), flat, axis=1), offsets < size[:, None]


def _chords(points: np.ndarray) -> np.ndarray:
    """(6, M) start x, y, chord vector x, y, its squared length (at least 1e-12: a chord is degenerate only
    on a closed path) and slack (furthest vertex from the chord) of each run of
    CHORD_SEGMENTS segments of a polyline (n, 2); the last run may be shorter."""
    first = np.arange(0, len(points) - 1, CHORD_SEGMENTS)  # (M,)
    start = points[first]
    chord = points[np.minimum(first + CHORD_SEGMENTS, len(points) - 1)] - start
    vertex = np.minimum(first[:, None] + np.arange(CHORD_SEGMENTS + 1), len(points) - 1)  # (M, B + 1)
    rel = points[vertex] - start[:, None]  # (M, B + 1, 2)
    len2 = np.maximum(chord[:, 0] ** 2 + chord[:, 1] ** 2, 1e-12)
    slack = segment_distance(
        rel[..., 0], rel[..., 1], chord[:, None, 0], chord[:, None, 1], len2[:, None]
    ).max(1)
    return np.stack([start[:, 0], start[:, 1], chord[:, 0], chord[:, 1], len2, slack])


def segment_distance(rel_x, rel_y, seg_x, seg_y, len2) -> np.ndarray:
    """Distance of points at rel_x, rel_y from a segment's start to the segment seg_x, seg_y of squared
    length len2 > 0 (broadcast); for bounds only (not Path.project's floats)."""
    u = np.minimum(np.maximum((rel_x * seg_x + rel_y * seg_y) / len2, 0.0), 1.0)
    off_x, off_y = rel_x - u * seg_x, rel_y - u * seg_y
    return np.sqrt(off_x * off_x + off_y * off_y)


@dataclass(frozen=True)
class PathWindows:
    """Segments first ... last - 1 of each path (Path.project's window) padded to E, and the chords
    holding them padded to C."""

    segments: np.ndarray  # (6, A, E) start x, y, segment x, y, squared length, arclength at the start
    in_window: np.ndarray  # (A, E) False on padding
    chords: np.ndarray  # (6, A, C) as PathSet.chords, slack -inf on padding

    def distance_lower_bound(self, rows: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """(P,) a lower bound of the distance from points xy (P, 2) to the windows of paths rows (P,):
        every window segment lies within its chord's slack of the chord (triangle inequality)."""
        start_x, start_y, chord_x, chord_y, len2, slack = np.take(self.chords, rows, axis=1)  # (P, C) each
        rel_x, rel_y = xy[:, 0, None] - start_x, xy[:, 1, None] - start_y
        to_chord = segment_distance(rel_x, rel_y, chord_x, chord_y, len2)
        return (to_chord - slack).min(1)

    def project(self, rows: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Path.project of points xy (P, 2) onto the windows of paths rows (P,) -> arclength (P,) of the
        closest point and signed lateral offset (P,)."""
        block = max(1, PROJECT_BLOCK_ELEMENTS // self.in_window.shape[1])
        parts = [self._project(rows[k : k + block], xy[k : k + block]) for k in range(0, len(rows), block)]
        if not parts:
            return np.zeros(0), np.zeros(0)
        return np.concatenate([s for s, _ in parts]), np.concatenate([d for _, d in parts])

    def _project(self, rows: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        start_x, start_y, seg_x, seg_y, seg_len2, s_start = np.take(self.segments, rows, axis=1)  # (P, E)
        rel_x = xy[:, 0, None] - start_x  # (P, E), components kept apart as in Path.project
        rel_y = xy[:, 1, None] - start_y
        u = np.clip((rel_x * seg_x + rel_y * seg_y) / seg_len2, 0.0, 1.0)
        off_x, off_y = rel_x - u * seg_x, rel_y - u * seg_y
        dist2 = np.where(self.in_window[rows], off_x**2 + off_y**2, np.inf)  # padding never the closest
        pair = np.arange(len(rows))
        best = dist2.argmin(1)  # (P,), the first of equals as in Path.project
        s = s_start[pair, best] + u[pair, best] * np.sqrt(seg_len2[pair, best])
        cross = seg_x[pair, best] * rel_y[pair, best] - seg_y[pair, best] * rel_x[pair, best]
        return s, np.sign(cross) * np.sqrt(dist2[pair, best])
