"""Optuna searches on a tiny trained model: a search killed for real and resumed loses and repeats no
trial, two workers share one study, an inference-only search reuses one checkpoint, a multi-objective search
exports its Pareto front, Lightning prunes a training trial, and bad definitions fail before any trial."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
import yaml
from conftest import ROOT, TINY_RUN, copy_run_store, run_script
from hydra import compose, initialize_config_dir
from optuna.trial import TrialState

from flowr2a.config_utils import from_dict
from flowr2a.search.definition import Objective, SearchDefinition, load_definition
from flowr2a.search.objective import make_objective
from flowr2a.search.study import budget_used, load_study, open_storage, rename_old_params
from flowr2a.tracking.run_store import RunStore

EVAL_ONLY = [*TINY_RUN, "evaluation.latency_scenes=0"]


@pytest.fixture(scope="module")
def trained(tiny_run, tmp_path_factory):
    """A run store holding one tiny trained model (a copy of the shared tiny run's: the trials add runs to
    it), the data root, and a folder for search definitions."""
    root = copy_run_store(tiny_run.runs, tmp_path_factory.mktemp("search") / "runs")
    sweeps = tmp_path_factory.mktemp("sweeps")
    return root, tiny_run.data, sweeps


def write_search(trained, name: str, **fields) -> Path:
    root, data, sweeps = trained
    definition = {
        "n_trials": 3, "sampler": "random", "heartbeat_s": 1, "grace_s": 3,
        "objectives": [{"metric": "selected@all/pdms", "direction": "maximize"}],
        "overrides": [*EVAL_ONLY, f"tracking.root={root}", f"data.root={data}"],
        "space": {"sampling.cfg_scale": {"type": "float", "low": 1.0, "high": 5.0}},
        **fields,
    }  # fmt: skip
    (sweeps / f"{name}.yaml").write_text(yaml.safe_dump(definition, sort_keys=False))
    return sweeps


def search_args(trained, name: str, *extra: str) -> list[str]:
    root, _, sweeps = trained
    return [name, "--sweeps-dir", str(sweeps), "--report-dir", str(root / "reports" / name), *extra]


def study_of(trained, name: str) -> optuna.Study:
    root, _, _ = trained
    return optuna.load_study(study_name=name, storage=f"sqlite:///{root / 'sweeps' / f'{name}.db'}")


def trial_states(database: Path) -> list[str]:
    """The trials' states, read-only from the SQLite file (opening it through Optuna would create its tables
    while the search process does); a running trial counts once its heartbeat is recorded and its parameters
    are drawn (a trial killed between its creation and its draw has none to be re-run with)."""
    if not database.exists():
        return []
    query = ("SELECT state, EXISTS (SELECT 1 FROM trial_heartbeats h WHERE h.trial_id = t.trial_id) "
             "AND EXISTS (SELECT 1 FROM trial_params p WHERE p.trial_id = t.trial_id) "
             "FROM trials t")  # fmt: skip
    try:
        with contextlib.closing(sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=1)) as db:
            return [state for state, beating in db.execute(query) if state != "RUNNING" or beating]
    except sqlite3.OperationalError:  # the tables are not there yet, or the file is locked for a write
        return []


def trial_records(trained, name: str) -> list[dict]:
    return [r for r in RunStore(trained[0]).records if r["grid"] == f"search_{name}"]


@pytest.mark.slow  # real processes killed and spawned: ~2 min in all
def test_a_killed_search_resumes_without_lost_or_duplicated_trials(trained):
    write_search(trained, "killed")
    command = [sys.executable, str(ROOT / "search.py"), *search_args(trained, "killed")]
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and process.poll() is None:  # kill it while a trial runs, after one finished
        time.sleep(0.3)
        states = trial_states(trained[0] / "sweeps" / "killed.db")
        if "COMPLETE" in states and "RUNNING" in states:
            os.kill(process.pid, signal.SIGKILL)
            break
    process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL, "the search ended before it could be killed"
    killed = study_of(trained, "killed").get_trials(states=(TrialState.RUNNING,))
    assert len(killed) == 1
    result = run_script("search.py", *search_args(trained, "killed"))
    assert result.returncode == 0, result.stderr[-3000:]
    study = study_of(trained, "killed")
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    failed = study.get_trials(states=(TrialState.FAIL,))
    assert len(complete) == 3 and budget_used(study) == 3  # the budget, exactly
    assert [t.number for t in failed] == [killed[0].number]  # the killed trial, failed by its heartbeat ...
    assert killed[0].params in [t.params for t in complete]  # ... and re-run with its parameters
    assert len({t.user_attrs["run_id"] for t in complete}) == 3
    summary = json.loads((trained[0] / "reports" / "killed" / "best.json").read_text())
    assert summary["trials"]["complete"] == 3 and summary["best"][0]["params"]["sampling.cfg_scale"] >= 1.0


@pytest.mark.slow
def test_two_workers_share_one_study_and_the_model_is_trained_once(trained):
    write_search(trained, "workers", n_trials=6)
    result = run_script("search.py", *search_args(trained, "workers", "--workers", "2"))
    assert result.returncode == 0, result.stderr[-3000:]
    study = study_of(trained, "workers")
    trials = study.get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 6 and [t.number for t in trials] == list(
        range(6)
    )
    assert len({t.user_attrs["pid"] for t in trials}) == 2  # both workers ran trials
    # A trial whose whole config matches a finished run (e.g. a point another study drew) is that run.
    by_id = {r["run_id"]: r for r in RunStore(trained[0]).records}
    records = [by_id[t.user_attrs["run_id"]] for t in trials]
    assert len({r["run_id"] for r in records}) == 6 and {r["training"]["status"] for r in records} == {
        "reused"
    }
    trainings = [r for r in RunStore(trained[0]).records if (r["training"] or {}).get("status") == "trained"]
    assert len(trainings) == 1  # the fixture's: every trial re-evaluated its checkpoint
    assert {r["training"]["from_run"] for r in records} == {trainings[0]["run_id"]}
    assert (trained[0] / "reports" / "workers" / "optimization_history.png").stat().st_size > 0


@pytest.mark.slow
def test_a_multi_objective_search_exports_its_pareto_front(trained):
    objectives = [{"metric": "selected@all/pdms", "direction": "maximize"},
                  {"metric": "cost/denoising_steps", "direction": "minimize"}]  # fmt: skip
    space = {"sampling.num_steps": {"type": "int", "low": 2, "high": 8},
             "sampling.t_min": {"type": "float", "low": 0.3, "high": 0.9}}  # fmt: skip
    write_search(trained, "pareto", objectives=objectives, space=space, sampler="nsga2")
    result = run_script("search.py", *search_args(trained, "pareto"))
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((trained[0] / "reports" / "pareto" / "best.json").read_text())
    front = summary["best"]
    assert front and all(len(t["values"]) == 2 for t in front)
    for t in front:  # cost/denoising_steps is ceil(K (1 - t_min)) of the trial
        steps, t_min = t["params"]["sampling.num_steps"], t["params"]["sampling.t_min"]
        assert t["values"][1] == pytest.approx(float(-(-steps * (1 - t_min) // 1)), abs=1)
    assert (trained[0] / "reports" / "pareto" / "pareto_front.png").stat().st_size > 0


class AlwaysPrune(optuna.pruners.BasePruner):
    def prune(self, study, trial) -> bool:
        return True


def test_lightning_prunes_a_training_trial_and_the_run_is_recorded_as_pruned(trained):
    root, data, _ = trained
    definition = from_dict(SearchDefinition, {
        "name": "prune", "objectives": [Objective("selected@all/pdms")],
        "pruning": {"kind": "median", "monitor": "val_loss"},
        "overrides": [*EVAL_ONLY, f"tracking.root={root}", f"data.root={data}", "stages.stage1_epochs=2"],
        "space": {"pair_draws.alpha": {"type": "float", "low": 0.1, "high": 0.9}},
    }, "prune")  # fmt: skip
    study = optuna.create_study(pruner=AlwaysPrune())
    trial = study.ask()
    with pytest.raises(optuna.TrialPruned):
        make_objective(definition, [])(trial)
    record = trial_records(trained, "prune")[-1]
    assert record["status"] == "pruned" and not record["training"]["done"]
    assert record["training"]["status"] == "trained"  # a training knob: this trial trains
    assert 0 in trial.storage.get_trial(trial._trial_id).intermediate_values  # reported after epoch 0


@pytest.mark.parametrize(
    "space, message",
    [
        ({}, "search space is empty"),
        ({"sampling.cfg_scale": {"type": "float", "low": 3.0, "high": 3.0}}, r"range \[3.0, 3.0\] is empty"),
        ({"sampling.cfg_scale": {"type": "float", "low": 1.0}}, "needs low and high"),
        ({"sampling.cfg_scale": {"type": "uniform", "low": 1.0, "high": 2.0}}, "needs type in"),
        (
            {
                "sampling.s_min": {"type": "float", "low": 0.5, "high": "@sampling.s_max"},
                "sampling.s_max": {"type": "float", "low": 0.8, "high": 1.0},
            },
            "listed before",
        ),
        ({"sampling.t_min": {"type": "categorical", "choices": []}}, "non-empty choices"),
    ],
)
def test_bad_search_spaces_fail_before_any_trial(tmp_path, space, message):
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"space": space}, sort_keys=False))
    with pytest.raises(ValueError, match=message):
        load_definition("bad", tmp_path)


def test_an_unknown_search_names_the_searches():
    result = run_script("search.py", "cfg_sampl")
    assert result.returncode != 0 and "cfg_sampling" in result.stderr and "kde_alpha" in result.stderr


def test_a_storage_that_cannot_be_opened_is_a_clear_error_and_keeps_the_study(tmp_path):
    definition = load_definition("cfg_sampling")
    for url in ("sqlite:////proc/no/such/dir/study.db", "postgresql://nobody@127.0.0.1:1/none"):
        with pytest.raises(ValueError, match="cannot be opened"):
            open_storage(url, definition)
    good = f"sqlite:///{tmp_path / 'study.db'}"
    study = optuna.create_study(storage=open_storage(good, definition), study_name="kept")
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=2)
    with pytest.raises(ValueError, match="cannot be opened"):
        open_storage("sqlite:////proc/no/such/dir/study.db", definition)
    assert len(optuna.load_study(study_name="kept", storage=good).trials) == 2


def test_the_shipped_searches_load_and_compose():
    for name in ("cfg_sampling", "kde_alpha", "steps_pareto"):
        definition = load_definition(name)
        with initialize_config_dir(str(ROOT / "conf"), version_base=None):
            compose("config", overrides=list(definition.overrides))  # every base override is a real key
        assert definition.n_trials >= 1


def test_a_bad_space_stops_the_search_before_its_first_trial(tmp_path):
    """A misspelled key or a range past a knob's bounds: refused at both ends before any trial, so no trial
    fails and none of the budget is spent."""
    import search

    for name, space in (
        ("typo", {"sampling.cfg_scal": {"type": "float", "low": 1.0, "high": 5.0}}),
        ("past", {"sampling.t_max": {"type": "float", "low": 0.6, "high": 1.5}}),
    ):
        definition = {
            "space": space,
            "overrides": [f"tracking.root={tmp_path / 'runs'}", f"data.root={tmp_path}"],
        }
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(definition))
        with pytest.raises(ValueError, match="the config refuses"):
            search.main([name, "--sweeps-dir", str(tmp_path), "--report-dir", str(tmp_path / "report")])
        study = optuna.load_study(
            study_name=name, storage=f"sqlite:///{tmp_path / 'runs' / 'sweeps' / f'{name}.db'}"
        )
        assert study.trials == [] and budget_used(study) == 0


def test_trials_the_config_refused_do_not_count_against_the_budget():
    from flowr2a.search.study import DEFINITION_ERROR

    study = optuna.create_study()
    study.add_trial(
        optuna.trial.create_trial(state=TrialState.FAIL, user_attrs={DEFINITION_ERROR: "refused"})
    )
    study.add_trial(optuna.trial.create_trial(state=TrialState.FAIL))  # an error while it ran: it counts
    study.add_trial(
        optuna.trial.create_trial(
            params={"x": 0.5}, distributions={"x": optuna.distributions.FloatDistribution(0, 1)}, value=1.0
        )
    )
    assert budget_used(study) == 2


def test_a_study_begun_before_the_pair_draws_rename_goes_on_with_its_trials_renamed(tmp_path, capsys):
    """kde_alpha's trials drew `sampler.alpha` before the key became `pair_draws.alpha`: loading the study
    renames them (a finished trial and a queued retry alike), so the sampler learns from them and the budget
    counts them once; another study in the same storage is left alone."""
    definition = load_definition("kde_alpha")
    storage = open_storage(f"sqlite:///{tmp_path / 'kde_alpha.db'}", definition)
    alpha = optuna.distributions.FloatDistribution(0.0, 1.0)
    old = optuna.create_study(storage=storage, study_name="kde_alpha", direction="maximize")
    for state, value in ((TrialState.COMPLETE, 0.7), (TrialState.WAITING, None)):  # WAITING: a retry
        old.add_trial(optuna.trial.create_trial(
            state=state, value=value, params={"sampler.alpha": 0.25}, distributions={"sampler.alpha": alpha}
        ))  # fmt: skip
    other = optuna.create_study(storage=storage, study_name="other")
    other.add_trial(optuna.trial.create_trial(
        params={"sampler.alpha": 0.5}, distributions={"sampler.alpha": alpha}, value=1.0
    ))  # fmt: skip

    study = load_study(definition, storage)
    assert [t.params for t in study.get_trials(deepcopy=False)] == [{"pair_draws.alpha": 0.25}] * 2
    assert budget_used(study) == 2
    assert "renamed {'sampler.alpha': 'pair_draws.alpha'}" in capsys.readouterr().err
    assert optuna.load_study(study_name="other", storage=storage).trials[0].params == {"sampler.alpha": 0.5}
    assert rename_old_params(storage, "kde_alpha") == {} and rename_old_params(storage, "no_such_study") == {}


@pytest.mark.slow
def test_two_search_commands_on_one_study_draw_their_own_parameters(trained):
    """Two separate `search.py` commands started together on one study (the README's several-machines
    pattern): each samples its own stream, kept in its trials, so no draw is repeated."""
    write_search(trained, "two_commands", n_trials=6)
    command = [sys.executable, str(ROOT / "search.py"), *search_args(trained, "two_commands")]
    processes = [
        subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=600)[0] for p in processes]
    assert [p.returncode for p in processes] == [0, 0], outputs[0][-2000:] + outputs[1][-2000:]
    trials = study_of(trained, "two_commands").get_trials(states=(TrialState.COMPLETE,))
    draws = [t.params["sampling.cfg_scale"] for t in trials]
    assert len(trials) == 6 and len(set(draws)) == 6
    streams = {t.user_attrs["sampler_stream"] for t in trials}
    assert len(streams) == 2 and {t.user_attrs["pid"] for t in trials} == {p.pid for p in processes}
    assert all(f"--sampler-stream {s}" in "".join(outputs) for s in streams)  # printed: a run can be replayed
