"""How scorer results are stored: each metric's on-disk encoding, lossless where it matters.

Per scene and vocabulary entry (V entries):
- binary flags (DAC, TLC, TTC, LK, C, HC): one bit each, packed along V;
- NC and DDC take {0, 0.5, 1}: uint8 codes 0 / 1 / 2;
- continuous scores (EP, PDMS, ...): float16 (absolute error <= 2.5e-4 on [0, 1]; progress in metres
  <= 0.03 m at 60 m);
- first collision / TTC steps: int8 (-1: none);
- `ttc_time` is a multiple of the 0.1 s projection grid: uint8 tenths of a second, exact;
- `ego_area` (8, 2) flags: the 16 bits of one uint16.
The human trajectory's labels are stored per scene in the same encodings, without the V axis.
"""

from __future__ import annotations

import numpy as np

from flowr2a.sim.result import ScoreResult

BINARY = ("dac", "tlc", "ttc", "ttc_v1", "lk", "c", "hc")
TERNARY = ("nc", "nc_v1", "ddc", "ddc_v1")
CONTINUOUS = ("progress", "ep", "ep_v1", "ep_safe", "pdms", "pdm_score", "epdms")
STEPS = ("collision_step", "ttc_step")
ARRAYS = ("ttc_time", "ego_area")
METRICS = BINARY + TERNARY + CONTINUOUS + STEPS + ARRAYS
TTC_TIME_RESOLUTION = 0.1  # s; the TTC projection offsets are multiples of it
TTC_TIME_MAX = np.iinfo(np.uint8).max * TTC_TIME_RESOLUTION  # s, the largest ttc_time its uint8 holds


def label_specs(num_vocab: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-scene shape and dtype of every stored label, vocabulary (`vocab.<m>`) and human (`human.<m>`)."""
    u8, f16, i8 = np.dtype(np.uint8), np.dtype(np.float16), np.dtype(np.int8)
    specs = {"vocab.density": ((num_vocab,), np.dtype(np.float32))}
    for prefix, per_trajectory, binary in (
        ("vocab", (num_vocab,), ((num_vocab + 7) // 8,)),
        ("human", (), ()),
    ):
        specs.update({f"{prefix}.{m}": (binary, u8) for m in BINARY})
        specs.update({f"{prefix}.{m}": (per_trajectory, u8) for m in TERNARY})
        specs.update({f"{prefix}.{m}": (per_trajectory, f16) for m in CONTINUOUS})
        specs.update({f"{prefix}.{m}": (per_trajectory, i8) for m in STEPS})
        specs[f"{prefix}.ttc_time"] = ((*per_trajectory, 40), u8)
        specs[f"{prefix}.ego_area"] = (per_trajectory, np.dtype(np.uint16))
    return specs


def encode(result: ScoreResult, packed: bool) -> dict[str, np.ndarray]:
    """Encoded labels of P scored trajectories; binary flags bit-packed along P when `packed`."""
    out = {}
    for m in BINARY:
        flags = _exact(getattr(result, m), (0.0, 1.0), m).astype(bool)  # (P,)
        out[m] = np.packbits(flags) if packed else flags.astype(np.uint8)
    for m in TERNARY:
        out[m] = (2 * _exact(getattr(result, m), (0.0, 0.5, 1.0), m)).astype(np.uint8)
    for m in CONTINUOUS:
        out[m] = getattr(result, m).astype(np.float16)
    for m in STEPS:
        out[m] = getattr(result, m).astype(np.int8)
    tenths = np.rint(result.ttc_time / TTC_TIME_RESOLUTION)  # (P, 40)
    if np.abs(tenths * TTC_TIME_RESOLUTION - result.ttc_time).max(initial=0) > 1e-6:
        raise ValueError("ttc_time holds values off the 0.1 s grid; its uint8 encoding would lose them")
    out["ttc_time"] = tenths.astype(np.uint8)
    out["ego_area"] = pack_ego_area(result.ego_area)
    return out


def _exact(values: np.ndarray, allowed: tuple[float, ...], name: str) -> np.ndarray:
    if not np.isin(values, allowed).all():
        raise ValueError(f"{name} holds values outside {allowed}: {np.unique(values)[:8]}")
    return values


def pack_ego_area(ego_area: np.ndarray) -> np.ndarray:
    """(..., 8, 2) bool -> (...,) uint16; bit 2k + j is flag j at 0.5 (k + 1) s."""
    flat = ego_area.reshape(*ego_area.shape[:-2], 16).astype(np.uint16)  # (..., 16)
    return (flat << np.arange(16, dtype=np.uint16)).sum(axis=-1, dtype=np.uint16)


def unpack_ego_area(codes: np.ndarray) -> np.ndarray:
    """(...,) uint16 -> (..., 8, 2) bool."""
    bits = (codes[..., None] >> np.arange(16, dtype=np.uint16)) & 1  # (..., 16)
    return bits.astype(bool).reshape(*codes.shape, 8, 2)


def bits_at(packed_bytes: np.ndarray, entries: np.ndarray) -> np.ndarray:
    """Flags of vocabulary entries `entries` from the bytes that hold them (`packed[..., entries >> 3]`);
    np.packbits puts entry 8k in the most significant bit of byte k."""
    return ((packed_bytes >> (7 - (entries & 7))) & 1).astype(bool)


def decode(name: str, stored: np.ndarray) -> np.ndarray:
    """Stored codes of metric `name` -> the scorer's values (float32, bool for ego_area, seconds)."""
    if name in TERNARY:
        return stored.astype(np.float32) / 2
    if name == "ttc_time":
        return (stored * TTC_TIME_RESOLUTION).astype(np.float32)  # the float32 nearest to each grid value
    if name == "ego_area":
        return unpack_ego_area(stored)
    if name in STEPS:
        return stored.astype(np.int64)
    return stored.astype(np.float32)
