"""A tiny grid and a tiny search browsed as a person would: `mlflow ui` and `optuna-dashboard` serve the run
store on localhost ports and headless Chromium opens them, finding the grid's runs with a metric and a
knob as columns, and the search's study with its trials; screenshots are saved (also to
$FLOWR2A_SCREENSHOTS, which is how reports/browse/ was made)."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest
import yaml
from browser import (
    chromium,
    free_port,
    missing_browser,
    mlflow_show_columns,
    mlflow_ui,
    page_showing,
    serving,
)
from conftest import ROOT, TINY_GRID, TINY_RUN, TINY_SINGLE, copy_run_store, run_script

from flowr2a.tracking.run_store import RunStore

pytestmark = pytest.mark.slow  # two trainings, a search and two servers: ~2 min
mlflow = pytest.importorskip("mlflow", reason='the UI extra: pip install -e ".[ui]"')
pytest.importorskip("optuna_dashboard", reason='the UI extra: pip install -e ".[ui]"')
if missing_browser():
    pytest.skip(missing_browser(), allow_module_level=True)

from flowr2a.tracking.mlflow_mirror import default_uri  # noqa: E402

sys.path.insert(0, str(ROOT))
import runs  # noqa: E402

SEARCH = "tiny_cfg"


@pytest.fixture(scope="module")
def browsed(tiny_run, tmp_path_factory):
    """A run store with the shared tiny run, a two-cell grid trained with logger=mlflow, and a three-trial
    inference-only search on the tiny run's model, mirrored into MLflow by `runs.py mlflow`."""
    root = copy_run_store(tiny_run.runs, tmp_path_factory.mktemp("browse") / "runs")
    grid = run_script("train.py", *TINY_GRID, "logger=mlflow", f"tracking.root={root}", f"data.root={tiny_run.data}",
                      *TINY_SINGLE)  # fmt: skip
    assert grid.returncode == 0, grid.stderr[-3000:]
    sweeps = root.parent / "sweeps"
    sweeps.mkdir()
    definition = {
        "n_trials": 3, "sampler": "random",
        "objectives": [{"metric": "selected@all/pdms", "direction": "maximize"}],
        "overrides": [*TINY_RUN, "evaluation.latency_scenes=0", f"tracking.root={root}", f"data.root={tiny_run.data}"],
        "space": {"sampling.cfg_scale": {"type": "float", "low": 1.0, "high": 5.0}},
    }  # fmt: skip
    (sweeps / f"{SEARCH}.yaml").write_text(yaml.safe_dump(definition, sort_keys=False))
    search = run_script(
        "search.py", SEARCH, "--sweeps-dir", str(sweeps), "--report-dir", str(root.parent / "report")
    )
    assert search.returncode == 0, search.stderr[-3000:]
    runs.main(["mlflow", "--root", str(root)])
    return root


def screenshot(driver, tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    assert driver.save_screenshot(str(path)), f"no screenshot {path}"
    if os.environ.get("FLOWR2A_SCREENSHOTS"):
        shutil.copy(path, Path(os.environ["FLOWR2A_SCREENSHOTS"]) / name)
    print(f"screenshot: {path}")
    return path


def test_mlflow_ui_lists_the_grid_with_a_metric_column_and_the_search(browsed, tmp_path):
    root = browsed
    grid = {r["cell"]: r for r in RunStore(root).records if r["grid"] == "table4"}
    client = mlflow.MlflowClient(default_uri(root))
    table4 = client.get_experiment_by_name("table4").experiment_id
    search = client.get_experiment_by_name(f"search_{SEARCH}").experiment_id
    port = free_port()
    ui = mlflow_ui(default_uri(root), port)
    with serving(ui, port, tmp_path / "mlflow_ui.log") as url, chromium() as driver:
        names = [f"{cell} seed=0 {record['run_id'][-8:]}" for cell, record in grid.items()]
        page_showing(driver, f"{url}/#/experiments/{table4}/runs", names)
        shown = mlflow_show_columns(driver, ["selected_all/pdms", "selected_all/ep", "training.reward.name"])
        for record in grid.values():
            assert str(record["metrics"]["selected@all/pdms"])[:5] in shown
        # The knob column: sigma_0's reward is per_timestep, which no run name says.
        assert "selected_all/pdms" in shown and "training.reward" in shown and "per_timestep" in shown
        screenshot(driver, tmp_path, "mlflow_grid_runs.png")
        trials = [r for r in RunStore(root).records if r["grid"] == f"search_{SEARCH}"]
        assert len(trials) == 3
        page_showing(driver, f"{url}/#/experiments/{search}/runs", ["3 matching runs"])


def test_optuna_dashboard_shows_the_study_and_its_trials(browsed, tmp_path):
    root = browsed
    storage = f"sqlite:///{root / 'sweeps' / f'{SEARCH}.db'}"
    port = free_port()
    command = ["optuna-dashboard", storage, "--host", "127.0.0.1", "--port", str(port)]
    with serving(command, port, tmp_path / "optuna_dashboard.log") as url, chromium() as driver:
        page_showing(driver, f"{url}/dashboard", [SEARCH])
        # The objective is named by its metric (search.study.load_study sets the study's metric names).
        study = ["History", "Best Trial", "sampling.cfg_scale", "selected@all/pdms"]
        page_showing(driver, f"{url}/dashboard/studies/1", study)
        screenshot(driver, tmp_path, "optuna_dashboard_study.png")
        trials = page_showing(
            driver, f"{url}/dashboard/studies/1/trials", ["3 Trials", "Trial 2", "Best Trial"]
        )
        run_ids = {r["run_id"] for r in RunStore(root).records if r["grid"] == f"search_{SEARCH}"}
        assert trials.count("Complete") >= 3 and "sampling.cfg_scale" in trials
        assert any(run_id in trials for run_id in run_ids)  # the trial's run record (user attribute run_id)
        screenshot(driver, tmp_path, "optuna_dashboard_trials.png")
