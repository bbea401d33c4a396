"""Build (nested, frozen) dataclass configs from plain mappings such as Hydra nodes, strictly.

Unknown keys, wrong nesting and empty (low > high) ranges are errors that name the key and what is
allowed, so a typo on the command line fails before any work starts.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any


def plain(cfg, key: str):
    """The resolved node `cfg[key]` of a Hydra / OmegaConf config as plain dicts and lists."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(cfg[key], resolve=True)


def from_dict(cls: type, data: Any, path: str):
    """`cls(**data)` with nested dataclasses built recursively and lists turned into tuples."""
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ValueError(f"{path} must be a mapping of {cls.__name__} fields; got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"unknown keys {unknown} in {path}; allowed: {sorted(fields)}")
    kwargs = {}
    for key, value in data.items():
        hint = hints[key]
        where = f"{path}.{key}"
        if dataclasses.is_dataclass(hint):
            kwargs[key] = from_dict(hint, value, where)
            continue
        if typing.get_origin(hint) is tuple:
            value = tuple(value)
            args = typing.get_args(hint)
            if (
                len(args) == 2
                and args[1] is not Ellipsis
                and len(value) == 2
                and all(isinstance(v, (int, float)) for v in value)
                and value[0] > value[1]
            ):
                raise ValueError(f"{where}={list(value)} is an empty range (low > high)")
        elif typing.get_origin(hint) is dict or hint is dict:
            value = dict(value)
        elif hint is float:
            value = finite_number(where, value)
        elif hint is int:
            value = whole_number(where, value)
        kwargs[key] = value
    return cls(**kwargs)


def finite_number(where: str, value: Any) -> float:
    """A float knob's value: a finite number (`x=1` is the same config as `x=1.0`: one fingerprint)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}={value!r}: must be a finite number")
    return float(value)


def whole_number(where: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{where}={value!r}: must be a whole number")
    return value


def check_finite(node: Any, path: str = "") -> None:
    """Every number of a plain config tree is finite: a NaN or an infinity anywhere names its key."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        where = f"{path}.{key}" if path else str(key)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{where}={value}: must be a finite number")
        check_finite(value, where)
