"""Named grids end to end on tiny data: the records they leave, skipping finished runs on a re-run,
re-evaluating a trained model for an inference-only change, and resuming a cut-off training."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import lightning as L
import pandas as pd
import pytest
import torch
from conftest import ROOT, TINY_GRID, TINY_RUN, TINY_SINGLE, composed, run_script

from flowr2a.tracking.run_record import is_dead
from flowr2a.tracking.run_store import RunStore

sys.path.insert(0, str(ROOT))
import train


def train_args(root: Path, data: Path, *extra: str) -> list[str]:
    return [*extra, f"tracking.root={root}", f"data.root={data}", *TINY_SINGLE]


@pytest.fixture(scope="module")
def grid(tiny_data, tmp_path_factory):
    """A run store holding the two cells of TINY_GRID (two trainings), and the data root."""
    root = tmp_path_factory.mktemp("runs")
    result = run_script("train.py", *train_args(root, tiny_data, *TINY_GRID))
    assert result.returncode == 0, result.stderr[-3000:]
    return root, tiny_data


def test_tiny_grid_leaves_complete_records(grid):
    root, _ = grid
    records = {r["cell"]: r for r in RunStore(root).records}
    assert set(records) == {"reward_score_only", "sigma_0"}
    for cell, record in records.items():
        config, metrics = record["config"], record["metrics"]
        assert record["status"] == "done" and record["grid"] == "table4" and record["seed"] == 0
        assert f"cell={cell}" in record["overrides"]
        assert (
            config["stages"]["stage2_epochs"] == 0 and config["sampling"]["num_proposals"] == 1
        )  # the preset
        assert record["training"]["status"] == "trained" and record["training"]["done"]
        assert Path(record["training"]["checkpoint"]).is_file()
        assert metrics["scenes"] == 4 and 0 <= metrics["selected@all/pdms"] <= 1
        assert all(math.isfinite(v) for v in metrics.values())
        assert record["git"]["revision"] and record["libraries"]["lightning"] == L.__version__
        assert record["started"] < record["ended"]
        csv = Path(record["dir"]) / "logs" / "version_0" / "metrics.csv"
        assert "val_loss" in csv.read_text().splitlines()[0] and len(pd.read_csv(csv)) >= 1
    assert records["reward_score_only"]["config"]["reward"]["name"] == "score_only"
    assert records["sigma_0"]["config"]["sigma"] == 0.0
    assert records["sigma_0"]["config"]["reward"]["name"] == "per_timestep"
    assert len({r["training_fingerprint"] for r in records.values()}) == 2


def test_rerunning_a_grid_skips_its_finished_runs(grid):
    root, data = grid
    before = sorted(p.parent.name for p in root.glob("**/run.json"))
    result = run_script("train.py", *train_args(root, data, *TINY_GRID))
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.count("skipped: run") == 2
    assert sorted(p.parent.name for p in root.glob("**/run.json")) == before
    assert not [p for p in root.glob("multirun/*/*") if p.is_dir() and not (p / "run.json").exists()]


def test_an_inference_only_change_re_evaluates_the_trained_model(grid):
    root, data = grid
    extra = ("cell=sigma_0", "seed=0", "+preset=single_proposal", "sampling.cfg_scale=2.0")
    result = run_script("train.py", *train_args(root, data, *extra))
    assert result.returncode == 0, result.stderr[-3000:]
    store = RunStore(root)
    source = next(r for r in store.records if r["cell"] == "sigma_0" and r["training"]["status"] == "trained")
    latest = store.records[-1]
    assert latest["training"]["status"] == "reused" and latest["training"]["from_run"] == source["run_id"]
    assert latest["config"]["sampling"]["cfg_scale"] == 2.0 and latest["status"] == "done"
    assert not (Path(latest["dir"]) / "checkpoints").exists()
    assert sum(r["training"]["status"] == "trained" for r in store.records) == 2  # no third training


def test_a_grid_is_a_multirun_and_an_unknown_grid_names_the_grids(tmp_path):
    single = run_script("train.py", "grid=table4", f"tracking.root={tmp_path}", f"data.root={tmp_path}")
    assert single.returncode != 0 and "is a multirun: python train.py -m grid=table4" in single.stderr
    unknown = run_script("train.py", "-m", "grid=tabel4", f"tracking.root={tmp_path}")
    assert unknown.returncode != 0 and "table4" in unknown.stderr and "selector_weights" in unknown.stderr
    assert not list(tmp_path.glob("**/run.json"))


class StopAfterFirstEpoch(L.Callback):
    """A crash as epoch 1 starts, after epoch 0's checkpoint was written."""

    def on_train_epoch_start(self, trainer, module):
        if trainer.current_epoch == 1:
            raise RuntimeError("simulated crash after epoch 0")


def test_a_cut_off_training_resumes_from_its_last_checkpoint(tiny_data, tmp_path):
    overrides = [*TINY_RUN, f"data.root={tiny_data}", f"tracking.root={tmp_path}", "stages.stage1_epochs=2",
                 "stages.stage2_epochs=0", "evaluation.latency_scenes=0"]  # fmt: skip
    cfg = composed(*overrides)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train.run_tracked(cfg, tmp_path / "first", overrides, [StopAfterFirstEpoch()])
    first = json.loads((tmp_path / "first" / "run.json").read_text())
    assert first["status"] == "failed" and "simulated crash" in first["error"]["traceback"]
    assert not first["training"]["done"]
    record = train.run_tracked(cfg, tmp_path / "second", overrides)
    assert record["status"] == "done" and record["training"]["status"] == "resumed"
    assert record["training"]["from_run"] == "first"
    checkpoint = torch.load(tmp_path / "second" / "checkpoints" / "last.ckpt", weights_only=False)
    assert (
        checkpoint["epoch"] == 1 and checkpoint["global_step"] == 2 * 3
    )  # epochs 0, 1 of 3 steps (12 scenes)
    logged = pd.read_csv(tmp_path / "second" / "logs" / "version_0" / "metrics.csv")
    assert set(logged["epoch"].dropna().astype(int)) == {1}  # epoch 0 was not trained again
    assert RunStore(tmp_path).results()["run_id"].tolist() == ["second"]  # the failed run is not a result


@pytest.mark.slow  # three tiny trainings as real processes, one killed: ~2 min
def test_a_training_killed_for_real_resumes_bit_identical(tiny_data, tmp_path):
    """SIGKILL once the first epoch's checkpoint is written: the record says `running` but is told dead; the
    rerun of the same command marks it failed, resumes it, and its final model equals an uninterrupted run's,
    tensor for tensor (at 078371e all 321 tensors differed)."""
    base = [*TINY_RUN, "stages.stage1_epochs=2", f"data.root={tiny_data}", "evaluation.latency_scenes=0"]
    cut = [*base, f"tracking.root={tmp_path / 'cut'}", f"hydra.run.dir={tmp_path / 'cut' / 'first'}"]
    process = subprocess.Popen([sys.executable, str(ROOT / "train.py"), *cut], cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    checkpoint = tmp_path / "cut" / "first" / "checkpoints" / "last.ckpt"
    deadline = time.time() + 300
    while time.time() < deadline and process.poll() is None and not checkpoint.exists():
        time.sleep(0.2)
    process.kill()  # SIGKILL: no handler, no last words
    process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL and checkpoint.exists(), "killed too late or too early"
    killed = json.loads((tmp_path / "cut" / "first" / "run.json").read_text())
    assert killed["status"] == "running" and f"process {process.pid}" in is_dead(
        killed
    )  # a dead run, told apart
    again = run_script("train.py", *cut[:-1], f"hydra.run.dir={tmp_path / 'cut' / 'second'}")
    assert again.returncode == 0, again.stderr[-3000:]
    resumed = json.loads((tmp_path / "cut" / "second" / "run.json").read_text())
    assert resumed["training"]["status"] == "resumed"
    killed = json.loads((tmp_path / "cut" / "first" / "run.json").read_text())
    assert (
        killed["status"] == "failed" and "the run died" in killed["error"]["message"]
    )  # marked by the rerun
    whole = run_script(
        "train.py",
        *base,
        f"tracking.root={tmp_path / 'whole'}",
        f"hydra.run.dir={tmp_path / 'whole' / 'run'}",
    )
    assert whole.returncode == 0, whole.stderr[-3000:]
    states = [torch.load(tmp_path / run / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"]
              for run in ("cut/second", "whole/run")]  # fmt: skip
    assert [k for k in states[1] if not torch.equal(states[0][k], states[1][k])] == []


def test_a_truncated_last_checkpoint_falls_back_to_the_epoch_checkpoint_beside_it(
    tiny_data, tmp_path, capsys
):
    overrides = [*TINY_RUN, f"data.root={tiny_data}", f"tracking.root={tmp_path}", "stages.stage1_epochs=2",
                 "stages.stage2_epochs=0", "evaluation.latency_scenes=0"]  # fmt: skip
    cfg = composed(*overrides)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train.run_tracked(cfg, tmp_path / "first", overrides, [StopAfterFirstEpoch()])
    last = tmp_path / "first" / "checkpoints" / "last.ckpt"
    last.write_bytes(last.read_bytes()[:1000])  # cut off while it was written
    (epoch,) = [p for p in last.parent.glob("*.ckpt") if p != last]
    record = train.run_tracked(cfg, tmp_path / "second", overrides)
    assert record["status"] == "done" and record["training"]["status"] == "resumed"
    assert record["training"]["resumed_from"] == str(epoch)
    assert f"not resuming from {last}" in capsys.readouterr().out
    epoch.write_bytes(b"")  # nothing readable is left: the third run trains from the start
    (tmp_path / "second" / "run.json").unlink()  # (so that it does not find the model trained)
    third = train.run_tracked(cfg, tmp_path / "third", overrides)
    assert third["training"]["status"] == "trained" and "training from the start" in capsys.readouterr().out
