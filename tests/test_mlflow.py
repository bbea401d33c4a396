"""The run store in MLflow: `logger=mlflow` logs a training's curves live into the MLflow run of its record,
and `runs.py mlflow` mirrors a store (params split into training and inference knobs, the record's metrics
and tags, the CSV curves, the artifacts, each status), idempotently. Needs the UI extra (mlflow)."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import ROOT, TINY_RUN, composed, copy_run_store, run_script

from flowr2a.app.build import check_logger
from flowr2a.tracking.run_store import RunStore

mlflow = pytest.importorskip("mlflow", reason='the UI extra: pip install -e ".[ui]"')
from flowr2a.tracking.mlflow_mirror import (  # noqa: E402
    CURVES_TAG,
    DIGEST_TAG,
    RUN_ID_TAG,
    default_uri,
    knob_params,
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


def with_status(store: Path, source: dict, status: str, **fields) -> str:
    """A copy of the run `source` in `store` whose record says `status` (a failed, pruned or running run)."""
    run_id = f"{source['run_id']}-{status}"
    folder = store / run_id
    shutil.copytree(source["dir"], folder)
    data = {k: v for k, v in source.items() if k != "dir"}
    data.update(run_id=run_id, status=status, **fields)
    (folder / "run.json").write_text(json.dumps(data))
    return run_id


def test_an_export_mirrors_every_status_and_a_second_one_duplicates_nothing(tiny_run, tmp_path, capsys):
    root = copy_run_store(tiny_run.runs, tmp_path / "runs")
    (done,) = RunStore(root).records
    error = {"type": "RuntimeError", "message": "training diverged", "traceback": ""}
    failed = with_status(root, done, "failed", metrics=None, error=error)
    pruned = with_status(root, done, "pruned", metrics=None, error={**error, "type": "TrialPruned"})
    running = with_status(root, done, "running", metrics=None, ended=None)

    runs.main(["mlflow", "--root", str(root)])
    assert "4 runs" in capsys.readouterr().out
    mirrored = mlflow_runs(root)
    assert {k: r.info.status for k, r in mirrored.items()} == {
        done["run_id"]: "FINISHED", failed: "FAILED", pruned: "KILLED", running: "RUNNING",
    }  # fmt: skip
    assert mirrored[failed].data.tags["error"] == "RuntimeError: training diverged"
    assert mirrored[pruned].data.tags["status"] == "pruned"
    ours = mirrored[done["run_id"]]
    assert ours.data.params == knob_params(done)  # every knob, training and inference apart
    assert {k.split(".")[0] for k in ours.data.params} == {"training", "inference"}
    assert ours.data.params["inference.sampling.cfg_scale"] == str(done["config"]["sampling"]["cfg_scale"])
    assert ours.data.tags["training_fingerprint"] == done["training_fingerprint"]
    assert ours.data.tags["git.revision"] == done["git"]["revision"] and ours.data.tags["seed"] == "0"
    assert ours.data.tags[CURVES_TAG] == "csv"  # trained with the CSV logger: its curves replayed
    csv = pd.read_csv(next(Path(done["dir"]).glob("logs/version_*/metrics.csv")))
    assert [v for _, v in history(root, ours, "val_loss")] == pytest.approx(csv["val_loss"].dropna().tolist())
    latency = {k for k in ours.data.metrics if k.startswith("latency/")}
    assert "latency/denoising_ms" in latency and "latency/total_ms" in latency
    assert artifacts(root, ours) == {"run.json", "scene_metrics.npz", "results.md", "training_curves.png"}
    assert history(root, mirrored[running], "val_loss") == []  # a live run's CSV log is not whole yet

    # The artifacts' copies of run.json under <root>/mlflow are not runs of the store.
    store = RunStore(root).records
    assert len(store) == 4 and not any(Path(r["dir"]).is_relative_to(root / "mlflow") for r in store)
    runs.main(["mlflow", "--root", str(root)])  # nothing changed: nothing written
    assert "4 unchanged" in capsys.readouterr().out
    again = mlflow_runs(root)
    assert again.keys() == mirrored.keys()
    assert history(root, again[done["run_id"]], "val_loss") == history(root, ours, "val_loss")
    assert history(root, again[done["run_id"]], "selected_all/pdms") == [
        (0, ours.data.metrics["selected_all/pdms"])
    ]

    # The running run ends: the next export updates its MLflow run in place.
    record = json.loads((root / running / "run.json").read_text())
    record.update(status="done", ended=done["ended"], metrics=done["metrics"])
    (root / running / "run.json").write_text(json.dumps(record))
    runs.main(["mlflow", "--root", str(root)])
    assert "1 updated" in capsys.readouterr().out
    final = mlflow_runs(root)
    assert len(final) == 4 and final[running].info.status == "FINISHED"
    assert final[running].data.metrics["selected_all/pdms"] == pytest.approx(
        done["metrics"]["selected@all/pdms"]
    )
    assert final[running].data.tags[DIGEST_TAG] != again[running].data.tags[DIGEST_TAG]
    assert history(root, final[running], "val_loss") == history(root, ours, "val_loss")  # replayed once ended


def test_bad_runs_commands_and_loggers_are_refused_by_name(tmp_path, capsys):
    with pytest.raises(SystemExit, match=r"--root .*nowhere is not a folder"):
        runs.main(["mlflow", "--root", str(tmp_path / "nowhere")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match=r"no run under .*empty with grid=table4"):
        runs.main(["list", "--root", str(tmp_path / "empty"), "--grid", "table4"])
    with pytest.raises(ValueError, match=r"logger.kind='wandb'; allowed: 'csv', 'tensorboard', 'mlflow'"):
        check_logger(composed("logger.kind=wandb"))
    check_logger(composed("logger=mlflow"))  # installed here: accepted
