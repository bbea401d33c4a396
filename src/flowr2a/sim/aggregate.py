"""Ego-progress normalisation, PDMS (v1), EPDMS (v2) and the human penalty filter (§3.5, §4)."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.config import ScorerConfig

FILTERED_V2 = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc")


def normalise_progress(
    progress: np.ndarray, multiplier: np.ndarray, threshold: float, v1: bool
) -> np.ndarray:
    """EP of every row of a batch scored together, against the batch's best admissible progress."""
    masked = progress * multiplier
    best = masked.max()
    if best > threshold:
        return np.clip((masked if v1 else progress) / best, 0.0, 1.0)
    return np.where(multiplier == 0.0, 0.0, 1.0) if v1 else np.ones_like(progress)


def ego_progress(
    progress, multiplier, reference_progress, reference_multiplier, config: ScorerConfig, v1: bool
):
    """(P,) EP for the scored trajectories; the reference plan joins every normalisation."""
    threshold = config.progress_distance_threshold
    if config.ep_normalisation == "batch":
        both = normalise_progress(
            np.append(reference_progress, progress),
            np.append(reference_multiplier, multiplier),
            threshold,
            v1,
        )
        return both[1:]
    # Pairwise [reference, trajectory] batches, as the official evaluation scores one agent at a time.
    best = np.maximum(progress * multiplier, reference_progress * reference_multiplier)
    safe_best = np.where(best > 0, best, 1.0)
    numerator = progress * multiplier if v1 else progress
    normalised = np.clip(numerator / safe_best, 0.0, 1.0)
    fallback = np.where(multiplier == 0.0, 0.0, 1.0) if v1 else np.ones_like(progress)
    return np.where(best > threshold, normalised, fallback)


def safety_masked_progress(ep: np.ndarray, nc: np.ndarray, ttc: np.ndarray) -> np.ndarray:
    """FlowR2A's EP: gated by NC = 1 and TTC = 1, divided by the best gated EP of the scored set."""
    gated = ep * ((nc == 1.0) & (ttc == 1.0))
    best = gated.max()
    return gated / best if best > 0 else np.zeros_like(gated)


def pdms(m: dict, config: ScorerConfig) -> np.ndarray:
    w_ep, w_ttc, w_c = config.pdms_weights
    return (
        m["nc_v1"]
        * m["dac"]
        * (w_ep * m["ep_v1"] + w_ttc * m["ttc_v1"] + w_c * m["c"])
        / (w_ep + w_ttc + w_c)
    )


def epdms(m: dict, config: ScorerConfig, with_ec: bool = True) -> np.ndarray:
    """EPDMS; where EC is NaN (or with_ec is False) its term and weight are dropped (denominator 14)."""
    w_ep, w_ttc, w_lk, w_hc, w_ec = config.epdms_weights
    gate = m["nc"] * m["dac"] * m["ddc"] * m["tlc"]
    base = w_ep * m["ep"] + w_ttc * m["ttc"] + w_lk * m["lk"] + w_hc * m["hc"]
    ec = m["ec"]
    defined = ~np.isnan(ec) & with_ec
    weighted = np.where(
        defined,
        (base + w_ec * np.nan_to_num(ec)) / (w_ep + w_ttc + w_lk + w_hc + w_ec),
        base / (w_ep + w_ttc + w_lk + w_hc),
    )
    return gate * weighted


def human_filtered(m: dict, human: dict) -> dict:
    """Set a sub-score to 1 wherever the human's own score for it is exactly 0 (v2 columns only)."""
    out = dict(m)
    for name in FILTERED_V2:
        if float(human[name][0]) == 0.0:
            out[name] = np.ones_like(m[name])
    return out
