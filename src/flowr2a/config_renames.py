"""Top-level config keys (and their config groups) that were renamed, and the refusal of their old names.

An old name on a command line is refused with the override spelled anew: `python train.py sampler.alpha=0.3`
-> "sampler was renamed pair_draws: pair_draws.alpha=0.3". Hydra would fail such an override itself, but
with "Key 'sampler' is not in struct", which does not say what to write instead; so the scripts check their
command line before Hydra parses it (`exit_if_renamed`), and the search checks the overrides each trial
composes (a search space key `sampler.alpha` is refused before the first trial).

Stored runs keep their fingerprints across a rename: `flowr2a.tracking.knobs` hashes a renamed key under its
old name and reads the records written before the rename.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable

# old name -> new name. "sampler" named the inverse-density (a, r) draws, the Euler ODE solver and Optuna's
# sampler at once; the draws are `pair_draws` now.
RENAMED = {"sampler": "pair_draws"}
# What may precede the key of a Hydra override: + (add), ++ (add or replace), ~ (delete).
_OVERRIDE = re.compile(r"(?P<prefix>\+\+|\+|~)?(?P<head>[^.@=/]+)(?P<rest>.*)", re.DOTALL)


def renamed_override(override: str) -> tuple[str, str] | None:
    """(old name, the override with its new name) if the override's top-level key or config group is a
    renamed one (`sampler.alpha=0.3`, `sampler=default`, `+sampler.x=1`, `~sampler`), else None."""
    match = _OVERRIDE.fullmatch(override)
    if match is None or match["head"] not in RENAMED:
        return None
    head = match["head"]
    return head, f"{match['prefix'] or ''}{RENAMED[head]}{match['rest']}"


def refuse_renamed(overrides: Iterable[str]) -> None:
    """ValueError naming the first override that uses an old name, and how to write it now."""
    for override in overrides:
        if override.startswith("-"):  # a flag of the script or of Hydra (-m, --cfg job), not an override
            continue
        renamed = renamed_override(override)
        if renamed is not None:
            old, fixed = renamed
            raise ValueError(f"{override}: {old} was renamed {RENAMED[old]}: {fixed}")


def exit_if_renamed(argv: list[str] | None = None) -> None:
    """For a script's `__main__`, before Hydra parses the command line: exit with the new spelling."""
    try:
        refuse_renamed(sys.argv[1:] if argv is None else argv)
    except ValueError as error:
        raise SystemExit(f"error: {error}") from None
