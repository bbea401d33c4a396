"""Where a report value's runs came from: their git revisions and whether each ran from a working tree with
uncommitted changes (`run.json`'s `git`). A cell or claim built from a dirty tree, or from runs of several
revisions, says so (`mark` in the tables, `text` in the claims and the evidence index)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from flowr2a.tracking.run_store import git_of

DIRTY_MARK = "†"  # some run came from a working tree with uncommitted changes
MIXED_MARK = "‡"  # the runs come from more than one revision
LEGEND = (
    f"{DIRTY_MARK}: some of the runs (or the trainings whose models they reused) ran from a working tree with "
    f"uncommitted changes; {MIXED_MARK}: they come from more than one git revision (`evidence/README.md` lists "
    "each run's)."
)


@dataclass(frozen=True)
class Provenance:
    runs: int
    revisions: tuple[str, ...]  # distinct, short, in first-seen order ("unknown" without a git record)
    dirty: int  # runs from a dirty tree

    @property
    def mark(self) -> str:
        return (DIRTY_MARK if self.dirty else "") + (MIXED_MARK if len(self.revisions) > 1 else "")

    @property
    def text(self) -> str:
        revisions = f"{len(self.revisions)} revision{'s' if len(self.revisions) != 1 else ''}"
        return f"{revisions}, {'clean' if not self.dirty else f'{self.dirty} of {self.runs} runs dirty'}"

    def __add__(self, other: Provenance) -> Provenance:
        revisions = tuple(dict.fromkeys(self.revisions + other.revisions))
        return Provenance(self.runs + other.runs, revisions, self.dirty + other.dirty)


def provenance_of(records: Iterable[dict]) -> Provenance:
    states = [git_of(r) for r in records]
    return Provenance(len(states), tuple(dict.fromkeys(r for r, _ in states)), sum(d for _, d in states))
