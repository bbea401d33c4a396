"""Top-level config keys (and their config groups) that were renamed, nested keys that moved to another
node, and the refusal of their old names.

An old name on a command line is refused with the override spelled anew: `python train.py sampler.alpha=0.3`
-> "sampler was renamed pair_draws: pair_draws.alpha=0.3"; `data.test.num_logs=50` -> the test split's
size moved to `evaluation.test_scenes` (in scenes: evaluation.test_scenes=200). Hydra would fail such an
override itself, but with "Key 'sampler' is not in struct", which does not say what to write instead; so
the scripts check their command line before Hydra parses it (`exit_if_renamed`), and the search checks the
overrides each trial composes (a search space key `sampler.alpha` is refused before the first trial).

Stored runs keep their fingerprints across a rename or a move: `flowr2a.tracking.knobs` hashes a renamed
key under its old name, and the moved test split in its legacy form (`flowr2a.tracking.test_split_move`),
and reads the records written before.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable

# old name -> new name. "sampler" named the inverse-density (a, r) draws, the Euler ODE solver and Optuna's
# sampler at once; the draws are `pair_draws` now.
RENAMED = {"sampler": "pair_draws"}
# The test split left the data config (a training knob: a larger test split retrained the model) for the
# evaluation's, counted in scenes (whole logs of world.log.frames_per_log): `data.test` -> this key.
TEST_SCENES = "evaluation.test_scenes"
FRAMES_PER_LOG = "world.log.frames_per_log"
# conf/world/default.yaml's, for the message's arithmetic (this module sits below the world's package; a test
# pins it to flowr2a.world.config.LogConfig).
DEFAULT_FRAMES_PER_LOG = 4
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


def moved_test_split(override: str, frames_per_log: int = DEFAULT_FRAMES_PER_LOG) -> str | None:
    """How to write an override of the moved `data.test` (`data.test.num_logs=50`, `data.test={...}`,
    `~data.test`) now, or None if it sets no key of it."""
    match = _OVERRIDE.fullmatch(override)
    key, _, value = (match["head"] + match["rest"]).partition("=") if match else ("", "", "")
    if key != "data.test" and not key.startswith("data.test."):
        return None
    if key == "data.test.num_logs" and value.strip().isdigit():
        logs = int(value)
        scenes = (
            f"{logs * frames_per_log} (data.test.num_logs x {FRAMES_PER_LOG} = {logs} x {frames_per_log})"
        )
    else:
        scenes = f"<scenes>, a positive multiple of {FRAMES_PER_LOG} (the default, 200, is 50 logs of 4)"
    return f"the test split's size is an evaluation knob now, in scenes: {TEST_SCENES}={scenes}"


def refuse_renamed(overrides: Iterable[str]) -> None:
    """ValueError naming the first override that uses an old name or a moved key, and how to write it now."""
    overrides = [o for o in overrides if not o.startswith("-")]  # not the flags (-m, --cfg job)
    for override in overrides:
        renamed = renamed_override(override)
        if renamed is not None:
            old, fixed = renamed
            raise ValueError(f"{override}: {old} was renamed {RENAMED[old]}: {fixed}")
        moved = moved_test_split(override, frames_per_log(overrides))
        if moved is not None:
            raise ValueError(f"{override}: {moved}")


def frames_per_log(overrides: list[str]) -> int:
    """The scenes per log the command line sets (its last `world.log.frames_per_log=n`), else the default."""
    values = [o.partition("=")[2] for o in overrides if o.lstrip("+").startswith(f"{FRAMES_PER_LOG}=")]
    return int(values[-1]) if values and values[-1].strip().isdigit() else DEFAULT_FRAMES_PER_LOG


def exit_if_renamed(argv: list[str] | None = None) -> None:
    """For a script's `__main__`, before Hydra parses the command line: exit with the new spelling."""
    try:
        refuse_renamed(sys.argv[1:] if argv is None else argv)
    except ValueError as error:
        raise SystemExit(f"error: {error}") from None
