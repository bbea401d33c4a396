"""Stored label encodings: lossless for flags, codes, steps and ttc_time; float16 within its precision."""

import dataclasses

import numpy as np
import pytest

from flowr2a.data.label_schema import (
    BINARY,
    TERNARY,
    bits_at,
    decode,
    encode,
    label_specs,
    pack_ego_area,
    unpack_ego_area,
)
from flowr2a.sim.result import ScoreResult


def random_result(p: int, rng: np.random.Generator) -> ScoreResult:
    values = {}
    for f in dataclasses.fields(ScoreResult):
        if f.name in BINARY:
            values[f.name] = rng.integers(0, 2, p).astype(float)
        elif f.name in TERNARY:
            values[f.name] = rng.integers(0, 3, p) / 2
        elif f.name in ("collision_step", "ttc_step"):
            values[f.name] = rng.integers(-1, 41, p)
        elif f.name == "ttc_time":
            values[f.name] = rng.integers(0, 6, (p, 40)) * 0.3
        elif f.name == "ego_area":
            values[f.name] = rng.random((p, 8, 2)) < 0.3
        elif f.name == "states":
            values[f.name] = np.zeros((p, 41, 11))
        else:
            values[f.name] = rng.random(p)
    return ScoreResult(**values)


def test_round_trip_and_specs():
    rng = np.random.default_rng(0)
    result = random_result(37, rng)  # not a multiple of 8: the last packed byte is partial
    stored = encode(result, packed=True)
    specs = label_specs(37)
    for name, array in stored.items():
        shape, dtype = specs[f"vocab.{name}"]
        assert array.shape == shape and array.dtype == dtype, name
    entries = np.arange(37)
    for m in BINARY:
        np.testing.assert_array_equal(bits_at(stored[m][entries >> 3], entries), getattr(result, m) == 1)
    for m in (*TERNARY, "collision_step", "ttc_step", "ego_area"):
        np.testing.assert_array_equal(decode(m, stored[m]), getattr(result, m), err_msg=m)
    np.testing.assert_array_equal(decode("ttc_time", stored["ttc_time"]), result.ttc_time.astype(np.float32))
    np.testing.assert_allclose(decode("ep", stored["ep"]), result.ep, rtol=2**-11, atol=1e-7)


def test_bits_follow_numpy_packbits_order():
    flags = np.array([1, 0, 0, 0, 0, 0, 0, 1, 1], dtype=bool)
    packed = np.packbits(flags)
    entries = np.arange(9)
    np.testing.assert_array_equal(bits_at(packed[entries >> 3], entries), flags)


def test_ego_area_packs_into_sixteen_bits():
    area = np.zeros((2, 8, 2), dtype=bool)
    area[0, 0, 0] = area[1, 7, 1] = True
    codes = pack_ego_area(area)
    assert codes.tolist() == [1, 1 << 15]
    np.testing.assert_array_equal(unpack_ego_area(codes), area)


def test_values_the_encoding_cannot_hold_are_refused():
    rng = np.random.default_rng(1)
    result = random_result(4, rng)
    with pytest.raises(ValueError, match="off the 0.1 s grid"):
        encode(dataclasses.replace(result, ttc_time=result.ttc_time + 0.05), packed=True)
    with pytest.raises(ValueError, match=r"nc holds values outside \(0.0, 0.5, 1.0\)"):
        encode(dataclasses.replace(result, nc=np.full(4, 0.25)), packed=True)
