"""Ragged integer ranges flattened into (owner, value) pairs: the vectorised form of
`for i: for v in range(first[i], first[i] + count[i])`, used by the grid indexes of the map and centreline."""

from __future__ import annotations

import numpy as np


def ragged_ranges(first: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(owner, value) pairs of the integer ranges first[i] .. first[i] + count[i] - 1 (count >= 0), each
    (count.sum(),), owners ascending and values ascending within an owner."""
    owner = np.repeat(np.arange(len(first)), count)
    value = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + first[owner]
    return owner, value
