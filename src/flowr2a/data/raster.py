"""The BEV raster shared by model inputs and targets: the grid, its pixel convention and the painters.

Image convention (the page of `flowr2a.viz.bev` with `ego_frame=True`): the ego rear axle at t0 is the
origin, x forward, y left. Row 0 is the FRONT edge (x = x_max) and rows run backwards (-x); column 0 is
the LEFT edge (y = y_max) and columns run to the right (-y). Pixel (r, c) covers

    x in [x_max - (r + 1) res, x_max - r res],   y in [y_max - (c + 1) res, y_max - c res],

so `imshow(image)` with matplotlib's default `origin="upper"` shows the ego driving up the page. The rear
axle is the image point (row, col) = (x_max / res, y_max / res) in continuous pixel coordinates, the
top-left corner of that pixel: (48, 32) for the default 64 x 64 grid at 1 m/px over x in [-16, 48] and
y in [-32, 32], so pixel (47, 31) lies just ahead-left of it and pixel (48, 32) just behind-right.

Painters take ego-frame geometry and return (H, W) bool masks; callers decide what a mask means. This
module knows nothing of scenes, so the input and target code paths share geometry, never data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

POLYLINE_STEP = 0.5  # px between samples of a polyline: every pixel the line crosses gets a sample


@dataclass(frozen=True)
class BevGrid:
    x_range: tuple[float, float] = (-16.0, 48.0)  # m behind (-) / ahead (+) of the ego rear axle
    y_range: tuple[float, float] = (-32.0, 32.0)  # m right (-) / left (+) of the ego rear axle
    resolution: float = 1.0  # m per pixel (square pixels)

    def validate(self, where: str) -> None:
        """Raise a ValueError naming `where`.<field> unless the grid is a whole number of pixels."""
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"{where}.resolution={self.resolution} must be a positive number of metres")
        for name in ("x_range", "y_range"):
            low, high = getattr(self, name)
            pixels = (high - low) / self.resolution
            if not high > low:
                raise ValueError(f"{where}.{name}={[low, high]} must have low < high")
            if abs(pixels - round(pixels)) > 1e-6:
                raise ValueError(
                    f"{where}.{name}={[low, high]} spans {high - low} m, not a whole number of "
                    f"{where}.resolution={self.resolution} m pixels"
                )

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W): rows along x, columns along y."""
        height = round((self.x_range[1] - self.x_range[0]) / self.resolution)
        width = round((self.y_range[1] - self.y_range[0]) / self.resolution)
        return height, width

    @property
    def ego_pixel(self) -> tuple[float, float]:
        """(row, col) of the ego rear axle in continuous pixel coordinates (a pixel corner when integral)."""
        return self.x_range[1] / self.resolution, self.y_range[1] / self.resolution

    def to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Ego-frame (..., 2) points -> (..., 2) continuous (row, col); pixel (r, c) spans [r, r+1) x [c, c+1)."""
        xy = np.asarray(xy, dtype=np.float64)
        row = (self.x_range[1] - xy[..., 0]) / self.resolution
        col = (self.y_range[1] - xy[..., 1]) / self.resolution
        return np.stack([row, col], axis=-1)

    def pixel_centres(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ego-frame x, y of the centres of pixels (rows, cols), broadcast together."""
        x = self.x_range[1] - (np.asarray(rows) + 0.5) * self.resolution
        y = self.y_range[1] - (np.asarray(cols) + 0.5) * self.resolution
        return x, y


def to_ego_frame(xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Global (..., 2) points into the frame of `pose` (x, y, heading): x along the heading, y to its left."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    dx, dy = xy[..., 0] - pose[0], xy[..., 1] - pose[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def _window(grid: BevGrid, pixels: np.ndarray) -> tuple[int, int, int, int] | None:
    """The clipped pixel window (r0, r1, c0, c1) holding the bounding box of (n, 2) pixel points."""
    height, width = grid.shape
    r0, c0 = np.floor(pixels.min(axis=0)).astype(int)
    r1, c1 = np.ceil(pixels.max(axis=0)).astype(int)
    r0, r1 = max(r0, 0), min(r1, height)
    c0, c1 = max(c0, 0), min(c1, width)
    if r1 <= r0 or c1 <= c0:
        return None
    return r0, r1, c0, c1


def polygon_mask(grid: BevGrid, rings: list[np.ndarray]) -> np.ndarray:
    """(H, W) bool: pixel centres inside any of the ego-frame rings (each (n, 2), open or closed)."""
    mask = np.zeros(grid.shape, dtype=bool)
    for ring in rings:
        if len(ring) < 3:
            continue
        pixels = grid.to_pixel(ring)  # (n, 2)
        window = _window(grid, pixels)
        if window is not None:
            r0, r1, c0, c1 = window
            mask[r0:r1, c0:c1] |= _scanline_fill(pixels, window)
    return mask


def _scanline_fill(ring: np.ndarray, window: tuple[int, int, int, int]) -> np.ndarray:
    """(h, w) bool even-odd inside test of the window's pixel centres for one (n, 2) pixel-space ring.

    A pixel centre is inside when an odd number of ring edges cross its row to its left. Working per row
    and edge, not per pixel and edge, keeps a 256 x 256 grid as cheap as a 64 x 64 one.
    """
    r0, r1, c0, c1 = window
    start, end = ring, np.roll(ring, -1, axis=0)  # (E, 2) edges, the ring closed
    centre_rows = np.arange(r0, r1)[:, None] + 0.5  # (h, 1)
    # Half-open rule: an edge crosses a row if exactly one end lies at or above it (no double vertices).
    crosses = (start[None, :, 0] <= centre_rows) != (end[None, :, 0] <= centre_rows)  # (h, E)
    rows, edges = np.nonzero(crosses)
    a, b = start[edges], end[edges]  # (X, 2) crossing edges, never horizontal
    t = (centre_rows[rows, 0] - a[:, 0]) / (b[:, 0] - a[:, 0])  # (X,)
    col = a[:, 1] + t * (b[:, 1] - a[:, 1])  # (X,) column coordinate of the crossing
    width = c1 - c0
    first = np.clip(np.floor(col - 0.5).astype(int) + 1 - c0, 0, width)  # first pixel whose centre is right
    toggles = np.bincount(rows * (width + 1) + first, minlength=(r1 - r0) * (width + 1))
    return (np.cumsum(toggles.reshape(r1 - r0, width + 1)[:, :width], axis=1) % 2).astype(bool)


def polyline_mask(grid: BevGrid, lines: list[np.ndarray]) -> np.ndarray:
    """(H, W) bool: pixels crossed by any ego-frame polyline (each (k, 2)), one pixel wide."""
    mask = np.zeros(grid.shape, dtype=bool)
    segments = [grid.to_pixel(np.stack([line[:-1], line[1:]], axis=1)) for line in lines if len(line) >= 2]
    if not segments:
        return mask
    seg = np.concatenate(segments)  # (S, 2, 2) start/end (row, col)
    height, width = grid.shape
    lo, hi = seg.min(axis=1), seg.max(axis=1)  # (S, 2)
    seg = seg[(hi[:, 0] >= 0) & (lo[:, 0] <= height) & (hi[:, 1] >= 0) & (lo[:, 1] <= width)]
    if not len(seg):
        return mask
    start, delta = seg[:, 0], seg[:, 1] - seg[:, 0]  # (S, 2)
    counts = np.ceil(np.hypot(delta[:, 0], delta[:, 1]) / POLYLINE_STEP).astype(int) + 1  # (S,) incl. ends
    which = np.repeat(np.arange(len(seg)), counts)  # (N,)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    t = (np.arange(counts.sum()) - first) / np.repeat(np.maximum(counts - 1, 1), counts)  # (N,) in [0, 1]
    points = start[which] + t[:, None] * delta[which]  # (N, 2)
    _set_pixels(mask, np.floor(points).astype(int))
    return mask


def box_mask(grid: BevGrid, boxes: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixel centres inside any ego-frame box (N, 5) = x, y, heading, length, width.

    Every box also marks the pixel holding its centre, so that objects smaller than a pixel (a pedestrian
    at 1 m/px) are never lost between pixel centres.
    """
    mask = np.zeros(grid.shape, dtype=bool)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    if not len(boxes):
        return mask
    centre = grid.to_pixel(boxes[:, :2])  # (N, 2)
    half_diagonal = 0.5 * np.hypot(boxes[:, 3], boxes[:, 4]) / grid.resolution  # (N,) px
    size = int(np.ceil(2.0 * half_diagonal.max())) + 2  # one window size for all boxes: vectorised
    start = np.floor(centre - 0.5 * size).astype(int)  # (N, 2)
    offsets = np.arange(size)
    rows = start[:, 0, None, None] + offsets[None, :, None]  # (N, size, 1)
    cols = start[:, 1, None, None] + offsets[None, None, :]  # (N, 1, size)
    x, y = grid.pixel_centres(rows, cols)  # (N, size, size) after broadcasting
    dx, dy = x - boxes[:, 0, None, None], y - boxes[:, 1, None, None]
    c, s = np.cos(boxes[:, 2])[:, None, None], np.sin(boxes[:, 2])[:, None, None]
    along, across = c * dx + s * dy, -s * dx + c * dy  # (N, size, size) box-frame coordinates
    inside = (np.abs(along) <= 0.5 * boxes[:, 3, None, None]) & (
        np.abs(across) <= 0.5 * boxes[:, 4, None, None]
    )
    rows, cols = np.broadcast_arrays(rows, cols)
    _set_pixels(mask, np.stack([rows[inside], cols[inside]], axis=-1))
    _set_pixels(mask, np.floor(centre).astype(int))
    return mask


def rectangle_mask(grid: BevGrid, rectangles: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels inside image-aligned rectangles (N, 4) = row0, row1, col0, col1 (ints, half-open)."""
    mask = np.zeros(grid.shape, dtype=bool)
    for r0, r1, c0, c1 in np.asarray(rectangles, dtype=int).reshape(-1, 4):
        mask[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = True
    return mask


def _set_pixels(mask: np.ndarray, pixels: np.ndarray) -> None:
    """Set the (N, 2) integer (row, col) pixels of `mask` that lie inside it."""
    height, width = mask.shape
    keep = (pixels[:, 0] >= 0) & (pixels[:, 0] < height) & (pixels[:, 1] >= 0) & (pixels[:, 1] < width)
    mask[pixels[keep, 0], pixels[keep, 1]] = True
