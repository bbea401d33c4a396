"""Paths as a stranger's checkout can read them: what is committed (a report's evidence, its Markdown) names
no folder of the machine it was made on.

An absolute path is written relative to the first of these folders it lies in: the folders the caller
names (a run record's `cwd`, where its relative paths resolve), this checkout, and — for a record made in
another checkout and written before records kept their `cwd` — the folder before the first component that
is a top-level name of the repository (`outputs/`, `src/`, `train.py`, ...). A path outside all of them is
written by its last component (the Python executable becomes `python`).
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
# A POSIX absolute path inside a text: at its start, or after a space, `=`, `:` or `,` (a path list), a quote,
# a bracket or a backtick.
ABSOLUTE = re.compile(r"(?<![^\s=:,(\[\"'`])/(?:[\w.@+-]+/)*[\w.@+-]+")


def portable(path: str, anchors: tuple[str, ...] = ()) -> str:
    """`path` relative to the first of `anchors` and this checkout it lies in (module docstring); a relative
    path as it is."""
    if not path.startswith("/"):
        return path
    for anchor in (*anchors, str(REPOSITORY)):
        if anchor and Path(path).is_relative_to(anchor):
            return str(Path(path).relative_to(anchor)) or "."
    parts = Path(path).parts[1:]
    for i, part in enumerate(parts):
        if part in TOP_LEVEL:
            return str(Path(*parts[i:]))
    return parts[-1] if parts else path


def portable_text(text: str, anchors: tuple[str, ...] = ()) -> str:
    """Every absolute path inside `text` made portable."""
    return ABSOLUTE.sub(lambda match: portable(match.group(0), anchors), text)


def portable_values(value, anchors: tuple[str, ...] = ()):
    """A JSON value with every string made portable (a record's command, overrides, config, checkpoint)."""
    if isinstance(value, dict):
        return {k: portable_values(v, anchors) for k, v in value.items()}
    if isinstance(value, list):
        return [portable_values(v, anchors) for v in value]
    return portable_text(value, anchors) if isinstance(value, str) else value
