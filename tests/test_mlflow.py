"""The run store in MLflow: `logger=mlflow` logs a training's curves live into the MLflow run of its record,
and `runs.py mlflow` mirrors a store (params split into training and inference knobs, the record's metrics
and tags, the CSV curves, the artifacts, each status), idempotently. Needs the UI extra (mlflow)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import ROOT, TINY_RUN, composed, copy_run_store, run_script

from flowr2a.app.build import check_logger
from flowr2a.tracking.run_record import utc_now
from flowr2a.tracking.run_store import RunStore

mlflow = pytest.importorskip("mlflow", reason='the UI extra: pip install -e ".[ui]"')
from flowr2a.tracking.mlflow_mirror import (  # noqa: E402
    CURVES_TAG,
    DIGEST_TAG,
    RUN_ID_TAG,
    default_uri,
    metric_name,
)

sys.path.insert(0, str(ROOT))
import runs  # noqa: E402


def mlflow_runs(root: Path) -> dict[str, mlflow.entities.Run]:
    """Every MLflow run of the run store's MLflow store, by its record's run id."""
    client = mlflow.MlflowClient(default_uri(root))
    experiments = [e.experiment_id for e in client.search_experiments()]
    found = client.search_runs(experiments, max_results=1000)
    by_record = {r.data.tags[RUN_ID_TAG]: r for r in found}
    assert len(by_record) == len(found), "two MLflow runs mirror one record"
    return by_record


def history(root: Path, mlflow_run, key: str) -> list[tuple[int, float]]:
    client = mlflow.MlflowClient(default_uri(root))
    return [(m.step, m.value) for m in client.get_metric_history(mlflow_run.info.run_id, key)]


def artifacts(root: Path, mlflow_run) -> set[str]:
    client = mlflow.MlflowClient(default_uri(root))
    return {a.path for a in client.list_artifacts(mlflow_run.info.run_id)}


def test_metric_names_become_mlflow_names():
    assert metric_name("selected@all/pdms") == "selected_all/pdms"
    assert metric_name("latency/total_ms") == "latency/total_ms"


def test_logger_mlflow_logs_the_curves_into_the_run_of_its_record(tiny_data, tmp_path):
    root = tmp_path / "runs"
    result = run_script(
        "train.py", "logger=mlflow", f"data.root={tiny_data}", f"tracking.root={root}", *TINY_RUN
    )
    assert result.returncode == 0, result.stderr[-3000:]
    (record,) = RunStore(root).records
    (run,) = mlflow_runs(root).values()
    assert run.data.tags[RUN_ID_TAG] == record["run_id"] and run.info.status == "FINISHED"
    assert run.data.tags[CURVES_TAG] == "lightning" and run.data.tags["model"] == "trained"
    # Stage 1 (epoch 0) and stage 2 (epoch 1) each validated once: two points of the live curve, which the
    # CSV log beside the record holds too.
    csv = pd.read_csv(next(Path(record["dir"]).glob("logs/version_*/metrics.csv")))
    assert [v for _, v in history(root, run, "val_loss")] == pytest.approx(csv["val_loss"].dropna().tolist())
    assert len(history(root, run, "val_loss")) == 2
    assert run.data.metrics["selected_all/pdms"] == pytest.approx(record["metrics"]["selected@all/pdms"])
    assert run.data.params["training.reward.name"] == "per_timestep"
    assert run.data.params["inference.sampling.num_proposals"] == "4"
    assert not any(key.startswith(("reward/", "model/")) for key in run.data.params)  # no module hparams
    assert artifacts(root, run) == {"run.json", "scene_metrics.npz", "results.md", "training_curves.png"}


def with_status(store: Path, source: dict, name: str, **fields) -> str:
    """A copy of the run `source` in `store` as the run `<source>-<name>`, its record changed by `fields`
    (a failed, pruned, running or dead run)."""
    run_id = f"{source['run_id']}-{name}"
    shutil.copytree(source["dir"], store / run_id)
    data = {k: v for k, v in source.items() if k != "dir"}
    data.update(run_id=run_id, **fields)
    (store / run_id / "run.json").write_text(json.dumps(data))
    return run_id


def finished_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_an_export_mirrors_every_status_and_a_second_one_duplicates_nothing(tiny_run, tmp_path, capsys):
    root = copy_run_store(tiny_run.runs, tmp_path / "runs")
    (done,) = RunStore(root).records
    error = {"type": "RuntimeError", "message": "training diverged", "traceback": ""}
    failed = with_status(root, done, "failed", status="failed", metrics=None, error=error)
    pruned = with_status(
        root, done, "pruned", status="pruned", metrics=None, error={**error, "type": "TrialPruned"}
    )
    live = {
        "status": "running",
        "metrics": None,
        "ended": None,
        "heartbeat": utc_now(),
        "host": socket.gethostname(),
    }
    running = with_status(root, done, "running", **live, pid=os.getpid())
    dead = with_status(root, done, "dead", **live, pid=finished_pid())  # killed: its process is gone

    runs.main(["mlflow", "--root", str(root)])
    assert "5 runs" in capsys.readouterr().out
    mirrored = mlflow_runs(root)
    assert {k: r.info.status for k, r in mirrored.items()} == {
        done["run_id"]: "FINISHED", failed: "FAILED", pruned: "KILLED", running: "RUNNING", dead: "FAILED",
    }  # fmt: skip
    assert mirrored[failed].data.tags["error"] == "RuntimeError: training diverged"
    assert mirrored[pruned].data.tags["status"] == "pruned"
    assert (
        "is not running" in mirrored[dead].data.tags["dead"] and mirrored[running].data.tags["dead"] == "None"
    )
    ours = mirrored[done["run_id"]]
    params, config = ours.data.params, done["config"]
    assert {k.split(".")[0] for k in params} == {"training", "inference"}
    assert params["training.batch_size"] == "4" and params["training.stages.stage1_epochs"] == "1"
    assert params["training.reward.name"] == "per_timestep" and params["training.sigma"] == str(
        config["sigma"]
    )
    assert (
        params["inference.sampling.cfg_scale"] == "5.0"
        and params["inference.evaluation.proposal_counts"] == "[1, 4]"
    )
    assert "training.sampling.cfg_scale" not in params and "inference.seed" not in params
    assert ours.data.tags["training_fingerprint"] == done["training_fingerprint"]
    assert ours.data.tags["git.revision"] == done["git"]["revision"] and ours.data.tags["seed"] == "0"
    assert (
        ours.data.tags["model"] == "trained" and ours.data.tags[CURVES_TAG] == "csv"
    )  # CSV logger: replayed
    csv = pd.read_csv(next(Path(done["dir"]).glob("logs/version_*/metrics.csv")))
    assert [v for _, v in history(root, ours, "val_loss")] == pytest.approx(csv["val_loss"].dropna().tolist())
    latency = {k for k in ours.data.metrics if k.startswith("latency/")}
    assert "latency/denoising_ms" in latency and "latency/total_ms" in latency
    assert artifacts(root, ours) == {"run.json", "scene_metrics.npz", "results.md", "training_curves.png"}
    assert history(root, mirrored[running], "val_loss") == []  # a live run's CSV log is not whole yet
    # The artifacts' copies of run.json under <root>/mlflow are not runs of the store.
    store = RunStore(root).records
    assert len(store) == 5 and not any(Path(r["dir"]).is_relative_to(root / "mlflow") for r in store)

    runs.main(["mlflow", "--root", str(root)])  # nothing changed: nothing written
    assert "5 unchanged" in capsys.readouterr().out
    # An update re-logs nothing the run has: forget the digest of the done run and export again.
    client = mlflow.MlflowClient(default_uri(root))
    client.delete_tag(ours.info.run_id, DIGEST_TAG)
    runs.main(["mlflow", "--root", str(root)])
    assert "1 updated" in capsys.readouterr().out
    again = mlflow_runs(root)
    assert again.keys() == mirrored.keys() and again[done["run_id"]].data.params == params
    for key in ("val_loss", "epoch", "selected_all/pdms", "latency/total_ms"):
        assert history(root, again[done["run_id"]], key) == history(root, ours, key)
    assert len(history(root, ours, "selected_all/pdms")) == 1

    # The running run ends: the next export updates its MLflow run in place and replays its curves.
    record = json.loads((root / running / "run.json").read_text())
    record.update(status="done", ended=done["ended"], metrics=done["metrics"])
    (root / running / "run.json").write_text(json.dumps(record))
    runs.main(["mlflow", "--root", str(root)])
    assert "1 updated" in capsys.readouterr().out
    final = mlflow_runs(root)
    assert len(final) == 5 and final[running].info.status == "FINISHED"
    assert final[running].data.metrics["selected_all/pdms"] == pytest.approx(
        done["metrics"]["selected@all/pdms"]
    )
    assert history(root, final[running], "val_loss") == history(root, ours, "val_loss")

    # A record the export cannot take (a config key no version classifies) is named; the others still go.
    with_status(root, done, "odd", config={**done["config"], "unclassified": 1})
    with pytest.raises(SystemExit, match=r"1 runs not exported:\n.*-odd .*unclassified"):
        runs.main(["mlflow", "--root", str(root)])
    assert "5 unchanged, 1 created" not in capsys.readouterr().out and len(mlflow_runs(root)) == 6


def test_a_run_that_dies_after_its_export_shows_failed_at_the_next(tiny_run, tmp_path, capsys):
    """Its record does not change when its process dies: the export still sees that it is dead."""
    root = copy_run_store(tiny_run.runs, tmp_path / "runs")
    (done,) = RunStore(root).records
    worker = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    live = {"status": "running", "metrics": None, "ended": None, "heartbeat": utc_now()}
    running = with_status(root, done, "running", **live, host=socket.gethostname(), pid=worker.pid)
    runs.main(["mlflow", "--root", str(root)])
    assert mlflow_runs(root)[running].info.status == "RUNNING"
    worker.kill()
    worker.wait()
    runs.main(["mlflow", "--root", str(root)])
    assert "1 updated" in capsys.readouterr().out
    assert mlflow_runs(root)[running].info.status == "FAILED"


def test_bad_runs_commands_and_loggers_are_refused_by_name(tmp_path, capsys):
    with pytest.raises(SystemExit, match=r"--root .*nowhere is not a folder"):
        runs.main(["mlflow", "--root", str(tmp_path / "nowhere")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match=r"no run under .*empty with grid=table4"):
        runs.main(["list", "--root", str(tmp_path / "empty"), "--grid", "table4"])
    with pytest.raises(ValueError, match=r"logger.kind='wandb'; allowed: 'csv', 'tensorboard', 'mlflow'"):
        check_logger(composed("logger.kind=wandb"))
    check_logger(composed("logger=mlflow"))  # installed here: accepted


def test_mlflow_that_fails_never_fails_the_run(tiny_run, tmp_path, capsys):
    """A store that cannot be opened, or a write that fails mid-training, is said and the run goes on (its
    CSV log and record are whole; the next export replays what MLflow lacks)."""
    from flowr2a.tracking.mlflow_logger import RecordMLFlowLogger, mirror_run, mlflow_logger

    unreachable = [
        "logger=mlflow",
        "logger.tracking_uri=sqlite:////proc/no/mlflow.db",
        f"tracking.root={tmp_path}",
    ]
    assert mlflow_logger(composed(*unreachable), tiny_run.run_dir) is None
    mirror_run(composed(*unreachable), tiny_run.run_dir)
    said = capsys.readouterr().out
    assert "no live MLflow logging for tiny_run" in said and "CSV only" in said
    assert "could not be mirrored into MLflow" in said and "python runs.py mlflow --root" in said

    logger = RecordMLFlowLogger(tracking_uri=default_uri(tmp_path), run_id="not-a-run-of-this-store")
    logger.log_metrics({"val_loss": 1.0}, step=0)  # MLflow raises inside: said once, then quiet
    logger.log_metrics({"val_loss": 0.5}, step=1)
    assert logger.broken and capsys.readouterr().out.count("MLflow logging stopped") == 1
