"""The whole study in one command, and many inference-only points of one model in one pass: each point is
still its own run (record, run fingerprint, skipped when done) and gets the numbers it would get alone."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest
import torch
from conftest import ROOT, TINY_RUN, TINY_SINGLE, composed, run_script

from flowr2a.app.build import build_data, load_trained
from flowr2a.evaluation.evaluate import EvaluationPoint, evaluate_planner, evaluate_points
from flowr2a.reports.grid_points import grid_points
from flowr2a.tracking.run_store import RunStore

# The cfg grid (7 CFG scales x 3 seeds on Table 4's per-timestep model) narrowed to seed 0 on tiny data:
# one training, then its 6 other points in one evaluation process.


@pytest.fixture(scope="module")
def study(tiny_data, tmp_path_factory):
    root, out = tmp_path_factory.mktemp("study_runs"), tmp_path_factory.mktemp("study_report")
    args = ["paper", "--only", "cfg", "--jobs", "2", "--root", str(root), "--out", str(out), "--no-report",
            "--", f"data.root={tiny_data}", *TINY_SINGLE, "seed=0"]  # fmt: skip
    first = run_script("study.py", *args)
    assert first.returncode == 0, first.stderr[-3000:] + first.stdout[-3000:]
    return root, args, first


def test_a_study_trains_each_model_once_and_evaluates_every_point_as_its_own_run(study, tiny_data):
    root, _, first = study
    assert "7 points in 1 grids (cfg); 0 done, 1 trainings and 6 inference-only points" in first.stdout
    records = [r for r in RunStore(root).records if r["status"] == "done"]
    points = grid_points("cfg", [f"data.root={tiny_data}", *TINY_SINGLE, "seed=0", f"tracking.root={root}"])
    assert sorted(r["run_fingerprint"] for r in records) == sorted(p.run_fingerprint for p in points)
    trained = [r for r in records if r["training"]["status"] == "trained"]
    assert len(trained) == 1
    assert {r["training"]["from_run"] for r in records if r["training"]["status"] == "reused"} == {
        trained[0]["run_id"]
    }
    assert all(r["evaluation_seconds"] > 0 and r["metrics"]["scenes"] == 4 for r in records)


def test_a_second_study_finds_everything_done(study):
    root, args, _ = study
    before = len(RunStore(root).records)
    again = run_script("study.py", *args)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "7 done, 0 trainings and 0 inference-only points" in again.stdout
    assert len(RunStore(root).records) == before


def test_the_dry_run_lists_the_tasks_with_estimates_from_recorded_runs(study):
    root, args, _ = study
    dry = [a if a != "cfg" else "table4" for a in args]
    table4 = run_script("study.py", *dry[: dry.index("--")], "--dry-run", *dry[dry.index("--") :])
    assert table4.returncode == 0, table4.stderr[-3000:]
    assert "5 points in 1 grids (table4)" in table4.stdout  # seed=0 narrows the 5 cells x 3 seeds
    assert table4.stdout.count("(recorded") >= 4  # the cfg study's runs price these trainings
    assert len(RunStore(root).records) == 7  # a dry run runs nothing


@pytest.mark.parametrize(
    "args, message",
    [
        (["papers"], "invalid choice: 'papers'"),
        (["paper", "--only", "table5"], "unknown entries ['table5']; allowed: table4"),
        (["paper", "--jobs", "0"], "'0': a positive integer"),
        (["paper", "--jobs", "-2"], "'-2': a positive integer"),
    ],
)
def test_bad_input_fails_before_any_run(args, message, tmp_path):
    result = run_script("study.py", *args, "--root", str(tmp_path / "runs"))
    assert result.returncode != 0 and message in result.stderr + result.stdout
    assert not (tmp_path / "runs").exists()


def test_points_evaluated_in_one_pass_equal_their_own_evaluations(tiny_run):
    cfg = composed(f"data.root={tiny_run.data}", *TINY_RUN)
    job, data, sampling, evaluation = build_data(cfg)
    data.setup("test")
    module = load_trained(tiny_run.checkpoint, cfg)
    evaluation = dataclasses.replace(evaluation, latency_scenes=0)
    variants = [sampling, dataclasses.replace(sampling, cfg_scale=2.0, num_proposals=6)]
    torch.manual_seed(0)
    together = evaluate_points(
        module.model, data.datasets["test"], [EvaluationPoint(s, evaluation) for s in variants], job.sim, 0
    )
    for point, variant in zip(together, variants):
        alone = evaluate_planner(module.model, data.datasets["test"], variant, evaluation, job.sim, 0)
        assert point.metrics == alone and point.seconds > 0
    assert together[0].metrics != together[1].metrics
    assert json.dumps(together[0].metrics)  # plain floats, as a record stores them
    scenes = together[1].scene_metrics  # one column per metric, the scenes in split order
    assert scenes["scene_index"].tolist() == list(range(len(data.datasets["test"])))
    for key in ("selected@all/pdms", "oracle/pdms", "anchor/pdms"):
        assert scenes[key].shape == (4,) and float(scenes[key].mean()) == pytest.approx(
            together[1].metrics[key]
        )


def test_a_fresh_process_builds_a_grid_point_that_uses_a_resolver(tmp_path):
    """`python -m flowr2a.app.point_runs` composes its points in a process of its own: objective_balance's
    `s_max: ${add:...}` must resolve there too (it failed the paper study's default-model evaluations)."""
    code = (
        "from hydra import compose, initialize_config_dir\n"
        "from flowr2a.app.build import build_data\n"
        f"with initialize_config_dir({str(ROOT / 'conf')!r}, version_base=None):\n"
        f"    cfg = compose('config', overrides=['grid=objective_balance', 'sampling.s_min=0.8', 'data.root={tmp_path}'])\n"
        "print(build_data(cfg)[2].s_max)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().splitlines()[-1] == "0.85"


def test_the_committed_evidence_is_done_and_new_seeds_run_alone(study, tiny_data, tmp_path):
    """A fresh clone has no run store, only the report's evidence: a point whose run fingerprint is there is
    done, its recorded seconds price the rest, and a grid grown by a seed plans that seed only."""
    import shutil

    from flowr2a.study.plan import plan_study

    root, _, _ = study
    evidence = tmp_path / "evidence"
    for record in RunStore(root).records:
        shutil.copytree(record["dir"], evidence / record["run_id"])
    store = RunStore(tmp_path / "no_store", evidence)
    base = [f"data.root={tiny_data}", *TINY_SINGLE, f"tracking.root={tmp_path / 'no_store'}"]
    same = plan_study(("cfg",), [*base, "seed=0"], store)
    assert len(same.done) == 7 and not same.tasks
    grown = plan_study(("cfg",), [*base, "seed=0,1"], store)
    assert len(grown.done) == 7 and {p.seed for t in grown.tasks for p in t.points} == {1}
    assert [len(t.points) for t in grown.trainings] == [1] and sum(
        len(t.points) for t in grown.evaluations
    ) == 6
    assert all(t.estimated_from.startswith("recorded") for t in grown.tasks)
