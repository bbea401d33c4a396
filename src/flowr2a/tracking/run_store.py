"""The run store: every run record under a root folder (at any depth), as records and as a pandas DataFrame.

Only `done` runs are results; running (or killed), failed and pruned runs are listed with their status and
never mixed into a table. A record that cannot be read is an error naming the file: nothing is skipped
silently and nothing is deleted.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from flowr2a.tracking.run_record import RECORD_NAME, STATUSES, RunRecord, is_dead, utc_now

REQUIRED = ("run_id", "status", "started", "training_fingerprint", "run_fingerprint", "config")
MLFLOW_DIR = "mlflow"  # <root>/mlflow: the store's MLflow mirror, whose artifacts hold copies of run.json


class CorruptRecordError(ValueError):
    pass


def read_record(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CorruptRecordError(
            f"run record {path} cannot be read ({error}); move it out of the run store or repair it"
        ) from error
    if not isinstance(data, dict):
        raise CorruptRecordError(
            f"run record {path} is not a JSON object; move it out of the run store or repair it"
        )
    missing = [key for key in REQUIRED if key not in data]
    if missing or data["status"] not in STATUSES:
        raise CorruptRecordError(
            f"run record {path} lacks {missing} or has status {data.get('status')!r} (allowed: {STATUSES}); "
            "move it out of the run store or repair it"
        )
    data["dir"] = str(path.parent)
    return data


def git_of(record: dict) -> tuple[str, bool]:
    """(short revision, dirty) of a run record; one without a git record counts as dirty (nothing says
    which code ran)."""
    git = record.get("git") or {}
    return str(git.get("revision") or "unknown")[:8], bool(git.get("dirty", True))


def run_preference(record: dict) -> tuple[bool, bool, str]:
    """How a finished run ranks among runs of one fingerprint (higher first): it stored per-scene metrics,
    it ran from a clean working tree, it started later."""
    scenes = record.get("scene_metrics")
    has_scenes = bool(scenes) and (Path(record["dir"]) / scenes).is_file()
    return has_scenes, not git_of(record)[1], record["started"]


class RunStore:
    def __init__(self, root: Path | str, *more: Path | str):
        """The records under `root`, and under `more` roots (a report's committed evidence) where a run id is
        not already found in an earlier root."""
        self.root = Path(root)
        records: dict[str, dict] = {}
        for folder in (self.root, *map(Path, more)):
            paths = sorted(folder.glob(f"**/{RECORD_NAME}")) if folder.is_dir() else []
            paths = [p for p in paths if p.relative_to(folder).parts[0] != MLFLOW_DIR]
            for record in map(read_record, paths):
                records.setdefault(record["run_id"], record)
        self.records = sorted(records.values(), key=lambda r: r["started"])
        self._chosen: dict[str, dict] | None = None  # `chosen_runs`, made on first use

    def mark_dead(self) -> list[str]:
        """Record every `running` run whose process is gone (`is_dead`) as `failed` with the reason, so it
        is not mistaken for a live one; returns their run ids. Its checkpoint stays for a resume."""
        marked = []
        for record in self.records:
            reason = is_dead(record)
            if reason:
                data = {k: v for k, v in record.items() if k != "dir"}
                error = {"type": "Killed", "message": f"the run died: {reason}", "traceback": ""}
                RunRecord(Path(record["dir"]) / RECORD_NAME, data).update(
                    status="failed", error=error, ended=utc_now()
                )
                record.update(status="failed", error=error)
                marked.append(record["run_id"])
        self._chosen = None  # statuses changed: choose again on the next lookup
        return marked

    def frame(self) -> pd.DataFrame:
        """One row per run: the record's fields, `config.<key path>` and `metrics.<name>` columns."""
        rows = [{k: v for k, v in r.items() if k not in ("error",)} for r in self.records]
        frame = pd.json_normalize(rows, sep=".") if rows else pd.DataFrame(columns=["run_id", "status"])
        frame["finished"] = frame["status"] == "done"
        return frame

    def results(self) -> pd.DataFrame:
        """The finished runs only: the rows every table and figure is made of."""
        frame = self.frame()
        return frame[frame["finished"]].reset_index(drop=True)

    # ------------------------------------------------------------------- lookups by fingerprint
    def chosen_runs(self) -> dict[str, dict]:
        """One finished run per run fingerprint, where several ran the same experiment: the one with
        per-scene metrics first, then one from a clean working tree, then the latest started."""
        if self._chosen is None:
            self._chosen = {}
            for record in (r for r in self.records if r["status"] == "done"):
                best = self._chosen.get(record["run_fingerprint"])
                if best is None or run_preference(record) >= run_preference(best):
                    self._chosen[record["run_fingerprint"]] = record
        return self._chosen

    def done_run(self, run_fingerprint: str) -> dict | None:
        """The finished run of exactly this experiment (`chosen_runs`' rule)."""
        return self.chosen_runs().get(run_fingerprint)

    def trained_checkpoint(self, training_fingerprint: str) -> tuple[dict, Path] | None:
        """The run that trained this model to the end, and its checkpoint (the run's evaluation may have
        failed; its model is still whole). Runs that reused a model are not sources: they point to one."""
        for record in reversed(self.records):
            training = record.get("training") or {}
            # `continued` (from a checkpoint the user gave) may mix configs: never a source.
            trained_here = training.get("status") in ("trained", "resumed") and training.get("done")
            if record["training_fingerprint"] == training_fingerprint and trained_here:
                checkpoint = Path(training["checkpoint"])
                if checkpoint.is_file():
                    return record, checkpoint
        return None

    def unfinished_checkpoint(self, training_fingerprint: str) -> tuple[dict, Path] | None:
        """The latest run whose training of this model was cut off and left a last checkpoint."""
        for record in reversed(self.records):
            training = record.get("training") or {}
            checkpoint = Path(record["dir"]) / "checkpoints" / "last.ckpt"
            if (
                record["training_fingerprint"] == training_fingerprint
                and training.get("status") in ("trained", "resumed")
                and not training.get("done")
                and checkpoint.is_file()
            ):
                return record, checkpoint
        return None
