"""k-means with k-means++ seeds and Lloyd steps, for vocabularies of up to 8192 centres over ~10^5 points.

scipy.cluster.vq.kmeans2 would be the library choice, but at V = 8192 (N = 134k, D = 24) its "++" seeding
recomputes the distances to every chosen seed at each step (O(V^2 N)) and each step holds all N x V
distances at once (4.4 GB, 8.3 s per iteration, measured). Here: a running minimum for the seeding (8.6 s)
and chunked assignments (2.3 s per iteration, 64 MB). Plain numpy, so equal inputs and seeds give
bit-identical centres in every process (shard jobs that each build the vocabulary must agree).
"""

from __future__ import annotations

import math

import numpy as np

ASSIGN_CHUNK = 2**24  # entries of the (rows, K) distance block assign() holds at once (64 MB)


def kmeans_pp(data: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """(k, D) k-means++ seeds among the rows of data (N, D). scipy's own "++" recomputes the distances to
    every chosen seed at each step (O(k^2 N)); keeping the running minimum makes it O(k N), and drawing in
    two levels (a block of rows, then a row) avoids a cumulative sum over all N rows per seed."""
    x = data.astype(np.float64)
    n = len(x)
    norms = (x * x).sum(axis=1)  # (N,)
    width = math.isqrt(n - 1) + 1  # rows per block; width**2 >= N, padded with zero weights
    nearest = np.zeros(width * width)  # (width**2,) squared distance of each row to its nearest seed
    blocks = nearest.reshape(width, width)  # (B, width) view
    distance = np.empty(n)
    chosen = np.empty(k, dtype=np.int64)
    chosen[0] = rng.integers(n)
    nearest[:n] = np.inf
    for i in range(k):
        if i > 0:
            chosen[i] = _draw_weighted(blocks, rng) if nearest.any() else rng.integers(n)
        c = chosen[i]
        np.matmul(x, x[c], out=distance)  # (N,) |x - c|^2 = |x|^2 - 2 x.c + |c|^2
        distance *= -2.0
        distance += norms + norms[c]
        np.maximum(distance, 0.0, out=distance)
        np.minimum(nearest[:n], distance, out=nearest[:n])
    return data[chosen].copy()


def _draw_weighted(blocks: np.ndarray, rng: np.random.Generator) -> int:
    """A flat index drawn with probability proportional to the weights blocks (B, width), not all zero."""
    block_sums = blocks.sum(axis=1)  # (B,)
    cum = np.cumsum(block_sums)
    r = rng.random() * cum[-1]
    b = min(int(np.searchsorted(cum, r, side="right")), len(cum) - 1)
    while block_sums[b] == 0:  # r fell on the far edge of the last non-empty block
        b -= 1
    within = np.cumsum(blocks[b])
    j = min(int(np.searchsorted(within, r - (cum[b] - block_sums[b]), side="right")), blocks.shape[1] - 1)
    while blocks[b, j] == 0:
        j -= 1
    return b * blocks.shape[1] + j


def assign(data: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest centre (N,) and squared distance (N,) of each row of data (N, D) to centres (K, D), through
    chunked matrix products (scipy's vq holds all N x K distances at once: 4 GB at V = 8192)."""
    data = data.astype(np.float32, copy=False)
    centres = centres.astype(np.float32)
    centre_norms = (centres * centres).sum(axis=1)  # (K,)
    labels = np.empty(len(data), dtype=np.int64)
    distance = np.empty(len(data), dtype=np.float32)
    chunk = max(1, ASSIGN_CHUNK // len(centres))
    for start in range(0, len(data), chunk):
        x = data[start : start + chunk]  # (n, D)
        score = x @ centres.T  # (n, K)
        score *= -2.0
        score += centre_norms  # |x - c|^2 - |x|^2
        rows = slice(start, start + len(x))
        labels[rows] = score.argmin(axis=1)
        distance[rows] = np.take_along_axis(score, labels[rows, None], axis=1)[:, 0] + (x * x).sum(axis=1)
    return labels, np.maximum(distance, 0.0)


def kmeans(data: np.ndarray, k: int, iterations: int, rng: np.random.Generator) -> np.ndarray:
    """(N,) labels in 0 .. k-1 of the rows of data (N, D) float32, every cluster non-empty. Any k <= N.

    k-means++ seeds, then at most `iterations` Lloyd steps (stopping early once no label changes); a
    cluster that empties keeps its centre. Clusters still empty at the end (duplicate points) are refilled
    with the worst represented points, one each, in order of their distance to their centre: deterministic,
    and it spends the spare entries where the vocabulary covers the data least.
    """
    if not 1 <= k <= len(data):
        raise ValueError(f"k={k} clusters need 1 <= k <= the number of points ({len(data)})")
    centres = kmeans_pp(data, k, rng).astype(np.float64)  # (k, D)
    labels = np.full(len(data), -1)
    for _ in range(iterations):
        new_labels, _ = assign(data, centres)
        if np.array_equal(new_labels, labels):
            break
        labels = new_labels
        counts = np.bincount(labels, minlength=k)  # (k,)
        sums = np.stack([np.bincount(labels, weights=column, minlength=k) for column in data.T], axis=1)
        filled = counts > 0
        centres[filled] = sums[filled] / counts[filled, None]  # (k, D) member means
    labels, distance = assign(data, centres)  # against the final centres
    empty = np.setdiff1d(np.arange(k), labels)
    if len(empty):
        worst = np.argsort(-distance, kind="stable")
        for cluster_id, point in zip(empty, _worst_movable(worst, labels, k, len(empty))):
            labels[point] = cluster_id
    return labels


def _worst_movable(order: np.ndarray, labels: np.ndarray, k: int, n: int) -> list[int]:
    """The first n points in `order` whose cluster keeps another member when they leave it."""
    counts = np.bincount(labels, minlength=k)
    taken = []
    for point in order:
        if len(taken) == n:
            break
        if counts[labels[point]] > 1:
            counts[labels[point]] -= 1
            taken.append(point)
    if len(taken) < n:
        raise ValueError(
            f"only {len(taken)} of {n} empty clusters could be refilled: too few distinct points"
        )
    return taken


def kmeans_anchors(trajectories: np.ndarray, k: int, iterations: int, seed: int) -> np.ndarray:
    """(N, P, 3) human trajectories -> (k, P, 3) float32 centres: clustered on xy (DiffusionDrive's 2P-d
    vectors), each centre the mean of its members, headings averaged through sin / cos."""
    if len(trajectories) < k:
        raise ValueError(
            f"model.num_anchors={k} k-means anchors need at least {k} training trajectories; "
            f"the train split has {len(trajectories)}"
        )
    xy = np.ascontiguousarray(trajectories[..., :2].reshape(len(trajectories), -1), dtype=np.float32)
    labels = kmeans(xy, k, iterations, np.random.default_rng(seed))  # (N,), every cluster non-empty
    return member_means(trajectories.astype(np.float64), labels, k)


def member_means(trajectories: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """(k, P, 3) float32 per-cluster means of (N, P, 3) poses: positions averaged, headings via sin/cos."""
    count = np.bincount(labels, minlength=k).astype(np.float64)[:, None]  # (k, 1)

    def mean(values: np.ndarray) -> np.ndarray:  # (N, P) -> (k, P)
        sums = np.zeros((k, values.shape[1]))
        np.add.at(sums, labels, values)
        return sums / count

    x, y, heading = np.moveaxis(trajectories, -1, 0)  # (N, P) each
    centres = [mean(x), mean(y), np.arctan2(mean(np.sin(heading)), mean(np.cos(heading)))]
    return np.stack(centres, axis=-1).astype(np.float32)  # (k, P, 3)
