"""The evidence of a committed report: the record (`run.json`) and the per-scene metrics of every run its
entries are made of, copied beside the report as `<out>/evidence/<run id>/`, so that `python report.py` on
a fresh clone, with no run store and no checkpoint, reproduces every table, curve and verdict (report.py
reads the evidence together with the run store; a run found in both is the store's).

No checkpoint travels: the parameter count of each trained model is written into its record
(`training.parameters`) instead. No path of the machine that made a run travels either: every path in a
copied record is written relative to its checkout (`flowr2a.portable_paths`). The evidence only grows: a
run's files are added or refreshed, never removed, so a report made from a smaller store keeps what an
earlier one committed. `evidence/README.md` indexes every run there: its grid, cell and seed, its git
revision and whether the tree was dirty, whether it has per-scene metrics, and which run a report cell
takes where several ran the same experiment (`RunStore.chosen_runs`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from flowr2a.file_io import write_atomically
from flowr2a.portable_paths import portable_values
from flowr2a.reports.results import GridResults, model_parameters, trained_by
from flowr2a.tracking.run_record import RECORD_NAME, SCENE_METRICS
from flowr2a.tracking.run_store import RunStore, git_of

EVIDENCE_DIR = "evidence"
INDEX = "README.md"


def used_records(grids: Iterable[GridResults]) -> list[dict]:
    """The records the grids' cells read: each found run and the run that trained its model (costs)."""
    used: dict[str, dict] = {}
    for results in grids:
        for record in filter(None, results.records.values()):
            used.setdefault(record["run_id"], record)
            source = trained_by(record, results.runs)
            if source is not None:
                used.setdefault(source["run_id"], source)
    return list(used.values())


def write_evidence(records: list[dict], folder: Path) -> int:
    """Copy each record (portable, with its model's parameter count) and its per-scene metrics under
    `folder`, then index the folder; returns how many runs were written or refreshed."""
    written = sum(_copy_run(record, folder) for record in records)
    write_index(folder)
    return written


def evidence_record(record: dict) -> bytes:
    """The committed form of a run's record: its paths portable, its model's parameter count added."""
    data = json.loads((Path(record["dir"]) / RECORD_NAME).read_text())
    training = data.get("training") or {}
    if training and "parameters" not in training and (count := model_parameters(record)) is not None:
        training["parameters"] = count
    anchors = (data["cwd"],) if data.get("cwd") else ()  # where the run's relative paths resolved
    return json.dumps(portable_values(data, anchors), indent=1).encode()


def _copy_run(record: dict, folder: Path) -> bool:
    source, target = Path(record["dir"]), folder / record["run_id"]
    text = evidence_record(record)
    target.mkdir(parents=True, exist_ok=True)
    changed = not (target / RECORD_NAME).is_file() or (target / RECORD_NAME).read_bytes() != text
    if changed:
        write_atomically(target / RECORD_NAME, lambda f: f.write(text))
    if (source / SCENE_METRICS).is_file() and source.resolve() != target.resolve():
        scenes = (source / SCENE_METRICS).read_bytes()
        write_atomically(target / SCENE_METRICS, lambda f: f.write(scenes))
    return changed


def write_index(folder: Path) -> None:
    """`<folder>/README.md`: one row per run in the evidence (module docstring)."""
    store = RunStore(folder)
    chosen = {r["run_id"] for r in store.chosen_runs().values()}
    by_fingerprint = {}
    for record in store.records:
        by_fingerprint.setdefault(record["run_fingerprint"], []).append(record["run_id"])
    dirty = sum(git_of(r)[1] for r in store.records)
    lines = [
        "# Evidence index",
        "",
        f"{len(store.records)} runs: the record (`run.json`) and per-scene metrics (`scene_metrics.npz`) of "
        f"every run a committed report used; {dirty} of them ran from a working tree with uncommitted changes "
        "(dirty). Where several runs have one run fingerprint, a report cell takes one: the one with "
        "per-scene metrics first, then one from a clean tree, then the latest started "
        "(`RunStore.chosen_runs`); the others say which run they yield to.",
        "",
        "| run | grid | cell / planner | seed | status | revision | dirty | per-scene metrics | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for record in sorted(store.records, key=lambda r: (str(r.get("grid")), r["started"])):
        revision, is_dirty = git_of(record)
        twins = by_fingerprint[record["run_fingerprint"]]
        note = ""
        if len(twins) > 1 and record["run_id"] not in chosen and record["status"] == "done":
            taken = next(t for t in twins if t in chosen)
            note = f"same run fingerprint as {taken}, which cells take"
        lines.append("| " + " | ".join([
            record["run_id"], str(record.get("grid") or "-"), str(record.get("cell") or record.get("planner")),
            str(record.get("seed")), record["status"], revision, "yes" if is_dirty else "no",
            "yes" if (Path(record["dir"]) / SCENE_METRICS).is_file() else "no", note,
        ]) + " |")  # fmt: skip
    (folder / INDEX).write_text("\n".join(lines) + "\n")
