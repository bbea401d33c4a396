"""The run store mirrored into MLflow, so that a grid's or a search's runs can be sorted, filtered and
compared side by side in `mlflow ui`.

One MLflow experiment per grid (a search's trials are the grid `search_<name>`; runs of no grid go to
`runs`), one MLflow run per run record, found again by its tag `flowr2a.run_id`. A run holds:
- params: the training knobs as `training.<key path>` and the inference knobs as `inference.<key path>`
  (`flowr2a.tracking.knobs`), so the UI can filter on either kind;
- metrics: the record's final metrics (latency per component included) at step 0, names made MLflow-safe
  (`selected@all/pdms` -> `selected_all/pdms`), plus `time/train_s` and `time/evaluation_s`; and the
  training curves, step by step: logged live by `logger=mlflow`, or replayed from the run's CSV log;
- tags: status, seed, planner, grid, cell, the two fingerprints, git revision and dirty flag, how the model
  came about (`model`: trained / resumed / reused / continued, and `from_run`), the error of a failed run,
  and the results table as the run's description;
- artifacts: run.json, scene_metrics.npz, results.md and training_curves.png.

MLflow's status follows the record: done -> FINISHED, failed -> FAILED, pruned -> KILLED, running ->
RUNNING (FAILED, with the tag `dead`, once its process is gone). The export is idempotent: a run whose record is unchanged since its last export (tag
`flowr2a.record_digest`) is left alone, and an update logs only what the MLflow run lacks, so a second
export never duplicates a run, a param or a metric value.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import json
import math
import re
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
from mlflow import MlflowClient
from mlflow.entities import Metric, Param, Run, RunTag
from mlflow.utils.validation import MAX_PARAM_VAL_LENGTH
from omegaconf import OmegaConf
from tqdm import tqdm

from flowr2a.evaluation.evaluate import results_table
from flowr2a.file_io import exclusive, sqlite_file
from flowr2a.tracking.knobs import split_knobs
from flowr2a.tracking.run_record import RECORD_NAME, SCENE_METRICS, is_dead
from flowr2a.tracking.run_store import MLFLOW_DIR
from flowr2a.viz.training_curves import curve_groups, draw_training_curves, read_log

RUN_ID_TAG = "flowr2a.run_id"
DIGEST_TAG = "flowr2a.record_digest"
CURVES_TAG = "flowr2a.curves"  # "lightning" (logged live) or "csv" (replayed by an export)
NO_GRID = "runs"
STATUS = {"running": "RUNNING", "done": "FINISHED", "failed": "FAILED", "pruned": "KILLED"}
MAX_TAG_CHARS = 5000


def default_uri(root: Path) -> str:
    """The MLflow store of a run store: SQLite beside the runs (one file; enough for the parallel jobs of one
    machine; on a cluster, use a tracking server: logger.tracking_uri=http://host:5000)."""
    return f"sqlite:///{(Path(root) / MLFLOW_DIR / 'mlflow.db').resolve()}"


def artifact_root(uri: str) -> Path | None:
    """Where a SQLite store's runs keep their artifacts: `artifacts/` beside its database file, so the
    store is one folder; None for any other store (a tracking server has its own artifact store)."""
    database = sqlite_file(uri)
    return None if database is None else database.parent / "artifacts"


@contextlib.contextmanager
def store_lock(uri: str) -> Iterator[None]:
    """For a SQLite store, a file lock beside its database: the steps two processes must not interleave
    (creating the tables, finding-or-creating an experiment or a record's run). A server serialises itself."""
    database = sqlite_file(uri)
    if database is None:
        yield
        return
    database.parent.mkdir(parents=True, exist_ok=True)
    with exclusive(database.with_name(f".{database.name}.lock")):
        yield


def open_client(uri: str) -> MlflowClient:
    """A client of `uri`, the store opened (and on first use created) under `store_lock`: two processes
    creating a SQLite store at once would race on its migrations, as Optuna's do."""
    with store_lock(uri):
        client = MlflowClient(tracking_uri=uri)
        client.search_experiments(max_results=1)
    return client


def metric_name(name: str) -> str:
    """An MLflow metric name: characters MLflow refuses (`@`) become `_`."""
    return re.sub(r"[^/\w.\- :]", "_", name)


def milliseconds(timestamp: str | None) -> int | None:
    return None if timestamp is None else int(dt.datetime.fromisoformat(timestamp).timestamp() * 1000)


def record_digest(record: dict, logs: list[Path], dead: str | None) -> str:
    """What an export mirrors of a record: the record itself (not its heartbeat, but whether its process is
    gone, `dead`: a run that died while `running` shows anew as FAILED) and its artifacts' sizes (its CSV
    `logs` among them)."""
    data = {k: v for k, v in record.items() if k not in ("dir", "heartbeat")}
    files = [(p.name, p.stat().st_size) for p in run_files(record, logs)]
    mirrored = [data, files, bool(dead)]
    return hashlib.sha256(json.dumps(mirrored, sort_keys=True, default=str).encode()).hexdigest()[:16]


def csv_logs(record: dict) -> list[Path]:
    """The run's CSV training logs (one per Lightning logger version), oldest first."""
    return sorted(Path(record["dir"]).glob("logs/version_*/metrics.csv"))


def run_files(record: dict, logs: list[Path]) -> list[Path]:
    folder = Path(record["dir"])
    return [p for p in (folder / RECORD_NAME, folder / SCENE_METRICS, *logs) if p.is_file()]


def csv_log(logs: list[Path]) -> pd.DataFrame | None:
    """The run's own CSV training log (the newest of its `csv_logs`), one row per (epoch, step), if it has
    any metric (a reused model has none: its curves are its source run's)."""
    log = read_log(logs[-1]) if logs else None
    return log if log is not None and curve_groups(log.columns) else None


def flat(knobs: dict, prefix: str) -> dict[str, object]:
    """Nested config -> {"prefix.key.path": leaf}; lists are leaves."""
    leaves = {}
    for key, value in knobs.items():
        if isinstance(value, dict) and value:
            leaves.update(flat(value, f"{prefix}.{key}"))
        else:
            leaves[f"{prefix}.{key}"] = value
    return leaves


def knob_params(record: dict) -> dict[str, str]:
    """`training.<path>` and `inference.<path>` -> value, as MLflow params (strings, at most its length)."""
    training, inference = split_knobs(OmegaConf.create(record["config"]))
    leaves = {**flat(training, "training"), **flat(inference, "inference")}
    text = {k: json.dumps(v) if isinstance(v, (list, dict)) else str(v) for k, v in leaves.items()}
    return {k: v[:MAX_PARAM_VAL_LENGTH] for k, v in text.items()}


def final_metrics(record: dict) -> dict[str, float]:
    metrics = {metric_name(k): float(v) for k, v in (record.get("metrics") or {}).items()}
    training = record.get("training") or {}
    if training.get("seconds") is not None:
        metrics["time/train_s"] = float(training["seconds"])
    if record.get("evaluation_seconds") is not None:
        metrics["time/evaluation_s"] = float(record["evaluation_seconds"])
    return metrics


def record_tags(record: dict, table: str | None, dead: str | None) -> dict[str, str]:
    """The run's tags; `table`, the record's results table, is its description; `dead`: `is_dead`'s."""
    training, git = record.get("training") or {}, record.get("git") or {}
    tags = {
        RUN_ID_TAG: record["run_id"],
        "status": record["status"],
        "seed": str(record.get("seed")),
        "planner": str(record.get("planner")),
        "grid": str(record.get("grid")),
        "cell": str(record.get("cell")),
        "training_fingerprint": record["training_fingerprint"],
        "run_fingerprint": record["run_fingerprint"],
        "model": str(training.get("status")),  # trained | resumed | reused | continued
        "dead": str(dead),  # why a `running` record's process is gone (shown as FAILED)
        "from_run": str(training.get("from_run")),
        "git.revision": str(git.get("revision")),
        "git.dirty": str(git.get("dirty")),
        "mlflow.source.git.commit": str(git.get("revision")),
        "host": str(record.get("host")),
        "overrides": " ".join(record.get("overrides") or []),
        "run_dir": record["dir"],
    }
    if record.get("error"):
        tags["error"] = f"{record['error']['type']}: {record['error']['message']}"
    if table is not None:
        tags["mlflow.note.content"] = table
    return {k: v[:MAX_TAG_CHARS] for k, v in tags.items()}


def run_name(record: dict) -> str:
    """What the runs table shows: the cell (or planner), the seed and the end of the run id."""
    return f"{record.get('cell') or record.get('planner')} seed={record.get('seed')} {record['run_id'][-8:]}"


def same(shown: float | None, value: float) -> bool:
    return shown is not None and (shown == value or (math.isnan(shown) and math.isnan(value)))


class Mirror:
    """Finds or creates the MLflow run of each record in the store at `uri`, and brings it up to date.
    `preload`: read each experiment's runs once, for an export of many records (one run's logger or end of
    run asks for its own run by tag instead of reading the whole grid's)."""

    def __init__(self, client: MlflowClient, uri: str, preload: bool = False):
        self.client, self.uri, self.artifacts, self.preload = client, uri, artifact_root(uri), preload
        self.experiments: dict[str, str] = {}
        self.known: dict[str, dict[str, Run]] = {}  # experiment id -> {record run id: MLflow run}

    def experiment_id(self, name: str) -> str:
        """Found or created (under `store_lock`, as `run_for` calls it)."""
        if name not in self.experiments:
            experiment = self.client.get_experiment_by_name(name)
            if experiment is None:
                location = (self.artifacts / name).resolve().as_uri() if self.artifacts else None
                # The kind tag opens the experiment on its runs table (MLflow 3 asks otherwise).
                experiment_id = self.client.create_experiment(
                    name,
                    artifact_location=location,
                    tags={"mlflow.experimentKind": "custom_model_development"},
                )
            else:
                experiment_id = experiment.experiment_id
            self.experiments[name] = experiment_id
        return self.experiments[name]

    def find(self, experiment_id: str, run_id: str) -> Run | None:
        """The record's MLflow run: from the experiment's runs read once (`preload`), else asked for by its
        tag (a live logger may have created it since)."""
        if experiment_id not in self.known:
            runs = self.client.search_runs([experiment_id], max_results=50_000) if self.preload else []
            self.known[experiment_id] = {
                r.data.tags[RUN_ID_TAG]: r for r in runs if RUN_ID_TAG in r.data.tags
            }
        if run_id not in self.known[experiment_id]:
            tagged = self.client.search_runs(
                [experiment_id], f"tags.`{RUN_ID_TAG}` = '{run_id}'", max_results=1
            )
            if tagged:
                self.known[experiment_id][run_id] = tagged[0]
        return self.known[experiment_id].get(run_id)

    def run_for(self, record: dict) -> tuple[Run, bool]:
        """The MLflow run of this record (as last read), and whether it was created now. Under `store_lock`:
        a training's logger and an export (or two jobs of a grid) never create one run or experiment twice."""
        with store_lock(self.uri):
            experiment_id = self.experiment_id(record.get("grid") or NO_GRID)
            found = self.find(experiment_id, record["run_id"])
            if found:
                return found, False
            run = self.client.create_run(
                experiment_id,
                start_time=milliseconds(record["started"]),
                tags={RUN_ID_TAG: record["run_id"]},
                run_name=run_name(record),
            )
        self.known[experiment_id][record["run_id"]] = run
        return run, True

    def export(self, record: dict) -> str:
        """Bring the record's MLflow run up to date: 'created', 'updated' or 'unchanged'."""
        # read once, so that the digest, the tags and the status agree (is_dead reads the clock)
        logs, dead = csv_logs(record), is_dead(record)
        digest = record_digest(record, logs, dead)
        run, created = self.run_for(record)
        if run.data.tags.get(DIGEST_TAG) == digest:  # as the experiment's runs were read: no query per run
            return "unchanged"
        mlflow_id = run.info.run_id
        if not created:  # a run created now holds nothing yet
            run = self.client.get_run(mlflow_id)  # what it holds now, to log only what it lacks
        self.log_params(mlflow_id, run, knob_params(record))
        ended = milliseconds(record.get("ended") or record["started"])
        self.log_metrics(mlflow_id, run, final_metrics(record), ended)
        log = csv_log(logs)
        if log is not None and not run.data.tags.get(CURVES_TAG) and record["status"] != "running":
            self.replay_curves(mlflow_id, log, milliseconds(record["started"]))  # a live CSV is not whole
        metrics = record.get("metrics")
        table = results_table(metrics, str(record.get("planner"))) if metrics else None
        self.log_artifacts(mlflow_id, record, log, table)
        tags = record_tags(record, table, dead)
        self.client.log_batch(mlflow_id, tags=[RunTag(k, v) for k, v in tags.items()])
        self.set_status(mlflow_id, record, dead)
        self.client.set_tag(mlflow_id, DIGEST_TAG, digest)  # last: an export cut off before it is redone
        return "created" if created else "updated"

    def log_params(self, mlflow_id: str, run: Run, params: dict[str, str]) -> None:
        """Only the params the run lacks (MLflow refuses to change a logged param; a record's knobs never
        change)."""
        new = [Param(k, v) for k, v in params.items() if k not in run.data.params]
        self.client.log_batch(mlflow_id, params=new)  # MLflow splits a batch at its own limits

    def log_metrics(self, mlflow_id: str, run: Run, metrics: dict[str, float], timestamp: int) -> None:
        """Only values the run does not show yet (a re-export adds no point to a metric's history)."""
        shown = run.data.metrics
        new = [Metric(k, v, timestamp, 0) for k, v in metrics.items() if not same(shown.get(k), v)]
        self.client.log_batch(mlflow_id, metrics=new)

    def replay_curves(self, mlflow_id: str, log: pd.DataFrame, start: int) -> None:
        """The CSV log's values as metric histories, step by step (timestamps from the run's `start`): the
        (metric, step) points the run lacks (a live logger cut off may have logged some), then the tag that
        they are there."""
        columns = [c for c in log.columns if c != "step"]  # epoch too
        have = {
            (m.key, m.step)
            for column in columns
            for m in self.client.get_metric_history(mlflow_id, metric_name(column))
        }
        long = log.melt(id_vars=["step"], value_vars=columns, var_name="column").dropna(subset=["value"])
        points = [
            Metric(metric_name(column), float(value), start + int(step), int(step))
            for step, column, value in long.itertuples(index=False)
            if (metric_name(column), int(step)) not in have
        ]
        self.client.log_batch(mlflow_id, metrics=points)
        self.client.set_tag(mlflow_id, CURVES_TAG, "csv")

    def log_artifacts(
        self, mlflow_id: str, record: dict, log: pd.DataFrame | None, table: str | None
    ) -> None:
        """run.json, scene_metrics.npz, results.md (the results `table`) and training_curves.png of the CSV
        `log` (each replaces its earlier copy)."""
        folder = Path(record["dir"])
        for path in (folder / RECORD_NAME, folder / SCENE_METRICS):
            if path.is_file():
                self.client.log_artifact(mlflow_id, str(path))
        with tempfile.TemporaryDirectory() as scratch:
            if table is not None:
                results = Path(scratch) / "results.md"
                results.write_text(table + "\n")
                self.client.log_artifact(mlflow_id, str(results))
            if log is not None:
                picture = Path(scratch) / "training_curves.png"
                draw_training_curves(log, run_name(record)).savefig(picture, dpi=80)
                self.client.log_artifact(mlflow_id, str(picture))

    def set_status(self, mlflow_id: str, record: dict, dead: str | None) -> None:
        """The record's status; a `running` record whose process is gone (`dead`, `is_dead`'s reason) shows
        as FAILED."""
        status = "FAILED" if dead else STATUS[record["status"]]
        if status == "RUNNING":
            self.client.update_run(mlflow_id, status=status)
        else:
            self.client.set_terminated(mlflow_id, status, end_time=milliseconds(record.get("ended")))


def export_records(records: list[dict], client: MlflowClient, uri: str) -> tuple[Counter, list[str]]:
    """Mirror every record (with a progress bar): counts of created / updated / unchanged runs, and one
    line per record that could not be exported (the others are exported all the same)."""
    mirror, counts, failures = Mirror(client, uri, preload=True), Counter(), []
    for record in tqdm(records, desc="mlflow export", unit="run"):
        try:
            counts[mirror.export(record)] += 1
        except Exception as error:
            failures.append(f"{record['run_id']} ({record['dir']}): {type(error).__name__}: {error}")
    return counts, failures
