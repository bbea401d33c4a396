"""The evidence of a committed report: the record (`run.json`) and the per-scene metrics of every run its
entries are made of, copied beside the report as `<out>/evidence/<run id>/`, so that `python report.py` on
a fresh clone, with no run store and no checkpoint, reproduces every table, curve and verdict (report.py
reads the evidence together with the run store; a run found in both is the store's).

No checkpoint travels: the parameter count of each trained model is written into its record
(`training.parameters`) instead. The evidence only grows: a run's files are added or refreshed, never
removed, so a report made from a smaller store keeps what an earlier one committed.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from flowr2a.file_io import write_atomically
from flowr2a.reports.results import GridResults, model_parameters, trained_by
from flowr2a.tracking.run_record import RECORD_NAME, SCENE_METRICS

EVIDENCE_DIR = "evidence"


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
    """Copy each record (with its model's parameter count) and its per-scene metrics under `folder`;
    returns how many runs were written or refreshed."""
    written = 0
    for record in records:
        source, target = Path(record["dir"]), folder / record["run_id"]
        if target.exists() and source.resolve() == target.resolve():
            continue  # read from the evidence itself
        data = json.loads((source / RECORD_NAME).read_text())
        training = data.get("training") or {}
        if training and "parameters" not in training and (count := model_parameters(record)) is not None:
            training["parameters"] = count
        text = json.dumps(data, indent=1).encode()
        target.mkdir(parents=True, exist_ok=True)
        if not (target / RECORD_NAME).is_file() or (target / RECORD_NAME).read_bytes() != text:
            write_atomically(target / RECORD_NAME, lambda f, text=text: f.write(text))
            written += 1
        if (source / SCENE_METRICS).is_file():
            scenes = (source / SCENE_METRICS).read_bytes()
            write_atomically(target / SCENE_METRICS, lambda f, scenes=scenes: f.write(scenes))
    return written
