"""How well a trajectory vocabulary covers held-out human driving: min-ADE (on the 8 poses at 0.5 s that
GTRS compares, and on all 40 at 0.1 s) and min-FDE at 4 s, each summarised as mean, median, p90 and the
share within 1 m / 2 m (the coverage report of build_vocab.py).
"""

from __future__ import annotations

import numpy as np

from flowr2a.data.vocabulary import VIEW, gtrs_view


def _distances(vocab_xy: np.ndarray, held_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """min-ADE (H,) and min-FDE (H,) of held-out (H, T, 2) to vocabulary (V, T, 2) trajectories."""
    ade, fde = np.empty(len(held_xy)), np.empty(len(held_xy))
    chunk = max(1, 2**24 // max(1, vocab_xy.shape[0] * vocab_xy.shape[1]))  # rows per ~16M distances
    for start in range(0, len(held_xy), chunk):
        h = held_xy[start : start + chunk]  # (h, T, 2)
        d = np.linalg.norm(h[:, None] - vocab_xy[None], axis=-1)  # (h, V, T)
        ade[start : start + chunk] = d.mean(axis=2).min(axis=1)
        fde[start : start + chunk] = d[:, :, -1].min(axis=1)
    return ade, fde


def _summary(values: np.ndarray) -> dict[str, float]:
    return {
        "mean": float(values.mean()),
        "median": float(np.median(values)),
        "p90": float(np.percentile(values, 90)),
        "within_1m": float((values <= 1.0).mean()),
        "within_2m": float((values <= 2.0).mean()),
    }


def min_ade(vocab: np.ndarray, held_out: np.ndarray, view: bool = True) -> np.ndarray:
    """(H,) distance in m (mean over poses, xy) of each held-out trajectory to its nearest vocabulary entry,
    on the 8 poses at 0.5 s (view) or on all 40."""
    steps = VIEW if view else slice(None)
    return _distances(vocab[:, steps, :2].astype(np.float64), held_out[:, steps, :2].astype(np.float64))[0]


def coverage(vocab: np.ndarray, held_out: np.ndarray) -> dict:
    """How well vocab (V, 40, 3) covers held_out (H, 40, 3) human trajectories: min-ADE on the 8 poses at
    0.5 s and on the 40 at 0.1 s, and min-FDE at 4 s (the last pose is in both, so one FDE serves both);
    each as mean, median, p90 (m) and share within 1 m / 2 m."""
    gtrs_view(vocab)
    gtrs_view(held_out)
    v, h = vocab.astype(np.float64), held_out.astype(np.float64)
    ade_8, fde = _distances(v[:, VIEW, :2], h[:, VIEW, :2])
    ade_40, _ = _distances(v[..., :2], h[..., :2])
    return {
        "num_held_out": len(held_out),
        "vocab_size": len(vocab),
        "min_ade_8": _summary(ade_8),
        "min_ade_40": _summary(ade_40),
        "min_fde": _summary(fde),
    }
