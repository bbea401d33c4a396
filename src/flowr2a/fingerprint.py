"""Content fingerprints of configurations: equal configs give equal fingerprints on any machine.

A fingerprint is the SHA-256 of a canonical JSON form (sorted keys, dataclasses as dicts, tuples as lists,
floats by `repr`), so that it does not depend on dict order, on YAML versus dataclass defaults or on the
Python process. Data stores and (later) trained models are keyed by them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any


def canonical(value: Any) -> Any:
    """A JSON-serialisable form of `value` with a single spelling per content."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return repr(value)  # 0.1 and 0.1000000001 differ; an int-valued float stays distinct from the int
    if hasattr(value, "item"):  # numpy scalars
        return canonical(value.item())
    raise TypeError(f"cannot fingerprint a value of type {type(value).__name__}: {value!r}")


def fingerprint(**parts: Any) -> str:
    """SHA-256 hex digest of the named parts, e.g. fingerprint(world=world_cfg, sim=scorer_cfg)."""
    text = json.dumps(canonical(parts), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
