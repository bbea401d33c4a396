"""Paths as a stranger's checkout can read them: what is committed (a report's evidence, its Markdown) names
no folder of the machine it was made on.

An absolute path is written relative to the checkout of this repository it lies in — this one, or another
checkout on the machine that made it (the folder before the first component that is a top-level name of the
repository: `outputs/`, `src/`, `train.py`, ...) — and a path outside any checkout by its last component (the
Python executable becomes `python`).
"""

from __future__ import annotations

import re
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]
# The repository's top-level names (and the default places of the run store and the data), by which a
# path into another checkout of it is recognised.
TOP_LEVEL = frozenset(
    {"outputs", "data", *(p.name for p in REPOSITORY.iterdir() if not p.name.startswith("."))}
)
# A POSIX absolute path inside a text: at its start, or after a space, `=`, a quote, a bracket or a backtick.
ABSOLUTE = re.compile(r"(?<![^\s=(\[\"'`])/(?:[\w.@+-]+/)*[\w.@+-]+")


def portable(path: str) -> str:
    """`path` relative to the checkout it lies in (module docstring); a relative path as it is."""
    if not path.startswith("/"):
        return path
    parts = Path(path).parts[1:]
    if Path(path).is_relative_to(REPOSITORY):
        return str(Path(path).relative_to(REPOSITORY)) or "."
    for i, part in enumerate(parts):
        if part in TOP_LEVEL:
            return str(Path(*parts[i:]))
    return parts[-1] if parts else path


def portable_text(text: str) -> str:
    """Every absolute path inside `text` made portable."""
    return ABSOLUTE.sub(lambda match: portable(match.group(0)), text)


def portable_values(value):
    """A JSON value with every string made portable (a record's command, overrides, config, checkpoint)."""
    if isinstance(value, dict):
        return {k: portable_values(v) for k, v in value.items()}
    if isinstance(value, list):
        return [portable_values(v) for v in value]
    return portable_text(value) if isinstance(value, str) else value
