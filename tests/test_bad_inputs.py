"""A battery of bad inputs across the entry points: each is refused before any work with an error that names
the bad value (and what is allowed), and nothing is written.

`python tests/test_bad_inputs.py` prints the battery as a table (case, what happened) for the code on the
path: run it on two revisions to compare them.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import ROOT, composed, run_script

sys.path.insert(0, str(ROOT))
import report
import train

# (command-line override of train.py, a pattern the error must contain): refused by train.build.
RUN_OVERRIDES = [
    ("sigma=nan", r"sigma=nan: must be a finite number"),
    ("sigma=-0.1", r"sigma=-0.1"),
    ("sampling.cfg_scale=nan", r"sampling.cfg_scale=nan"),
    ("sampling.cfg_scale=-inf", r"sampling.cfg_scale=-inf"),
    ("sampling.cfg_scale=-1", r"sampling.cfg_scale=-1.0 must be >= 0"),
    ("sampling.score_weights.ep=nan", r"sampling.score_weights.ep=nan"),
    ("sampling.score_weights.ep=-1", r"'ep': -1.*must be a number >= 0"),
    ("sampling.score_weights={ep:0,ttc:0,hc:0}", r"at least one > 0"),
    ("+sampling.score_weights.lk=1", r"\['lk'\] are not weighted metrics"),
    ("sampling.guided_rewards=[nc,foo]", r"\['foo'\]"),
    ("evaluation.proposal_counts=[1,100]", r"\[100\] exceed sampling.num_proposals=60"),
    ("evaluation.proposal_counts=[0]", r"proposal_counts=\[0\]"),
    ("batch_size=four", r"batch_size='four': must be a whole number"),
    ("seed=abc", r"seed='abc': must be a whole number"),
    ("seed=-1", r"seed=-1 must be >= 0"),
    ("batch_size=0", r"batch_size=0 must be >= 1"),
    ("threads=0", r"threads=0 must be >= 1"),
    ("label_workers=-2", r"label_workers=-2"),
    ("num_workers=1.5", r"num_workers=1.5: must be a whole number"),
    ("sampling.num_steps=2.5", r"sampling.num_steps=2.5: must be a whole number"),
    ("sampling.num_proposals=0", r"num_proposals=0"),
    ("sampling.t_min=nan", r"sampling.t_min=nan"),
    ("sampling.s_max=1.5", r"s_max=1.5"),
    ("sampling.t_max=1.5", r"t_max=1.5"),
    ("stage2_sampling.cfg_scale=inf", r"stage2_sampling.cfg_scale=inf"),
    ("stages.stage2_lr=nan", r"stages.stage2_lr=nan"),
    ("stages.stage2_epochs=-1", r"stage2_epochs"),
    ("optim.lr=nan", r"optim.lr=nan"),
    ("losses.decoder=inf", r"losses.decoder=inf"),
    ("model.flow_min_denominator=nan", r"model.flow_min_denominator=nan"),
    ("data.train.num_logs=ten", r"data.train.num_logs='ten': must be a whole number"),
    ("sampler.alpha=nan", r"sampler.alpha=nan"),
    ("pair_draws.alpha=nan", r"pair_draws.alpha=nan"),
    ("pair_draws.alpha=1.5", r"pair_draws.alpha=1.5 must be in \[0, 1\]"),
    ("sampler=default", r"sampler was renamed pair_draws: pair_draws=default"),
    ("evaluation.split=holdout", r"evaluation.split='holdout'"),
    ("evaluation.batch_size=0", r"evaluation.batch_size=0"),
    ("evaluation.latency_scenes=-1", r"latency_scenes=-1"),
    ("evaluation.test_scenes=6", r"test_scenes=6 must be a positive multiple of world.log.frames_per_log=4"),
    ("evaluation.test_scenes=0", r"evaluation.test_scenes=0 must be a positive multiple"),
    ("evaluation.test_scenes=ten", r"evaluation.test_scenes='ten': must be a whole number"),
    ("+trainer.max_epochs=3", r"stages.stage1_epochs"),
    ("reward.specs.0.target=0.7", r"target=0.7; allowed"),
]


@pytest.mark.parametrize(("override", "message"), RUN_OVERRIDES)
def test_a_bad_run_knob_is_refused_before_any_work(override, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        train.build(composed(f"data.root={tmp_path}", override))
    assert not any(tmp_path.iterdir())  # nothing was labeled or written


def write_definition(folder: Path, name: str, **fields) -> Path:
    definition = {"space": {"sampling.cfg_scale": {"type": "float", "low": 1.0, "high": 5.0}}, **fields}
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(definition, sort_keys=False))
    return folder


SEARCHES = [  # (definition fields, pattern): refused by load_definition or check_space
    ({"space": {"sampling.cfg_scal": {"type": "float", "low": 1.0, "high": 5.0}}}, r"refuses sampling.cfg_scal=1.0"),
    ({"space": {"sampling.t_max": {"type": "float", "low": 0.9, "high": 1.5}}}, r"refuses sampling.t_max=1.5"),
    ({"space": {"sampling.cfg_scale": {"type": "float", "low": -2.0, "high": 5.0}}}, r"cfg_scale=-2.0"),
    ({"space": {"reward": {"type": "categorical", "choices": ["per_timestep", "per_step"]}}}, r"reward=per_step"),
    ({"n_trials": "many"}, r"n_trials='many': must be a whole number"),
    ({"n_trials": 0}, r"n_trials=0 must be >= 1"),
    ({"heartbeat_s": 10, "grace_s": 5}, r"heartbeat_s=10 < grace_s=5"),
    ({"sampler": "grid"}, r"sampler='grid'; allowed"),
    ({"space": {"sampler.alpha": {"type": "float", "low": 0.0, "high": 1.0}}},
     r"refuses sampler.alpha=0.0: .*sampler was renamed pair_draws: pair_draws.alpha=0.0"),
    ({"overrides": ["sampler.decoder_draws=40"]},
     r"sampler was renamed pair_draws: pair_draws.decoder_draws=40"),
]  # fmt: skip


@pytest.mark.parametrize(("fields", "message"), SEARCHES)
def test_a_bad_search_definition_is_refused_before_any_trial(fields, message, tmp_path):
    from flowr2a.search.definition import load_definition
    from flowr2a.search.objective import check_space

    with pytest.raises(ValueError, match=message):
        check_space(load_definition("bad", write_definition(tmp_path, "bad", **fields)), [])


def test_a_bad_report_command_is_refused_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(SystemExit, match=r"--root .*runz: no such run store"):
        report.main(["--root", str(tmp_path / "runz"), "--out", str(out)])
    with pytest.raises(SystemExit, match=r"unknown grid\(s\) \['tabel1'\]"):
        report.main(["--root", str(tmp_path), "--out", str(out), "--grids", "tabel1"])
    with pytest.raises(SystemExit, match=r"sampler was renamed pair_draws: pair_draws.alpha=0.3"):
        report.main(["--root", str(tmp_path), "--out", str(out), "--", "data=paper", "sampler.alpha=0.3"])
    assert not out.exists()


# --- a renamed config key (flowr2a.config_renames): its old name is refused with the new spelling ----------
@pytest.mark.parametrize(
    ("override", "fixed"),
    [
        ("sampler.alpha=0.3", "pair_draws.alpha=0.3"),
        ("sampler=default", "pair_draws=default"),
        ("+sampler.extra=1", "+pair_draws.extra=1"),
        ("++sampler.alpha=0.1,0.6", "++pair_draws.alpha=0.1,0.6"),  # a multirun sweep
        ("~sampler", "~pair_draws"),
        ("sampler@stage2=default", "pair_draws@stage2=default"),
    ],
)
def test_an_old_key_is_spelled_anew(override, fixed):
    from flowr2a.config_renames import refuse_renamed, renamed_override

    assert renamed_override(override) == ("sampler", fixed)
    message = f"^{re.escape(override)}: sampler was renamed pair_draws: {re.escape(fixed)}$"
    with pytest.raises(ValueError, match=message):
        refuse_renamed(["seed=1", override])


def test_keys_that_only_look_like_an_old_one_pass():
    from flowr2a.config_renames import refuse_renamed, renamed_override

    for override in ("sampling.cfg_scale=3", "sampling@stage2_sampling=default", "sampler_stream=2",
                     "model.sampler=1", "hydra/launcher=joblib", "tracking.grid=sampler"):  # fmt: skip
        assert renamed_override(override) is None, override
    refuse_renamed(["-m", "--cfg", "job", "pair_draws.alpha=0.3"])  # flags are not overrides


SCRIPTS = ["train.py", "evaluate.py", "conditioning.py", "data_stats.py", "label.py"]


@pytest.mark.parametrize("script", SCRIPTS)
def test_a_script_refuses_an_old_key_before_hydra_and_writes_nothing(script, tmp_path):
    result = run_script(script, "sampler.alpha=0.3", f"hydra.run.dir={tmp_path / 'run'}")
    assert result.returncode != 0
    assert "sampler.alpha=0.3: sampler was renamed pair_draws: pair_draws.alpha=0.3" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "run").exists()


# --- the test split's size moved from data.test.num_logs (logs) to evaluation.test_scenes (scenes) ----------
NEW_KNOB = "the test split's size is an evaluation knob now, in scenes: evaluation.test_scenes="


@pytest.mark.parametrize(
    ("overrides", "fixed"),
    [
        (["data.test.num_logs=50"], "200 (data.test.num_logs x world.log.frames_per_log = 50 x 4)"),
        (["world.log.frames_per_log=2", "+data.test.num_logs=3"], "6 (data.test.num_logs x world.log.frames_per_log = 3 x 2)"),
        (["data.test.num_logs=10,20"], "<scenes>, a positive multiple of world.log.frames_per_log"),
        (["data.test={num_logs:5}"], "<scenes>, a positive multiple"),
        (["~data.test"], "<scenes>, a positive multiple"),
    ],
)  # fmt: skip
def test_the_old_test_split_size_names_the_new_knob(overrides, fixed):
    from flowr2a.config_renames import refuse_renamed

    with pytest.raises(ValueError, match=f"^{re.escape(overrides[-1])}: {re.escape(NEW_KNOB + fixed)}"):
        refuse_renamed(["seed=1", *overrides])
    refuse_renamed(["data.train.num_logs=3", "data.tests=1", "evaluation.test_scenes=8"])  # not the old key


@pytest.mark.parametrize("script", ["train.py", "label.py", "evaluate.py"])
def test_a_script_refuses_the_old_test_split_size_and_writes_nothing(script, tmp_path):
    result = run_script(script, "data.test.num_logs=50", f"data.root={tmp_path / 'data'}",
                        f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    assert result.returncode != 0 and f"data.test.num_logs=50: {NEW_KNOB}200" in result.stderr
    assert "Traceback" not in result.stderr and not any(tmp_path.iterdir())


def test_a_study_refuses_an_old_key_before_it_plans():
    import study

    with pytest.raises(SystemExit, match=r"sampler was renamed pair_draws: pair_draws.alpha=0.3"):
        study.main(["paper", "--dry-run", "--", "sampler.alpha=0.3"])
    with pytest.raises(SystemExit, match=r"data.test.num_logs=3000: .* evaluation.test_scenes=12000"):
        study.main(["paper", "--dry-run", "--", "data=paper", "data.test.num_logs=3000"])


@pytest.mark.parametrize("content", [b"", b"\x8f\x02not a checkpoint at all" * 40])
def test_an_empty_or_random_checkpoint_is_named_as_unreadable(content, tmp_path):
    from flowr2a.app.build import load_checkpoint

    path = tmp_path / "last.ckpt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=r"last.ckpt cannot be read as a Lightning checkpoint"):
        load_checkpoint(composed(f"+checkpoint={path}"))


def test_a_checkpoint_of_another_planner_kind_names_the_kinds(tmp_path):
    """A baseline's checkpoint (its hyper-parameters: `epochs`, no reward) given to FlowR2A's evaluation."""
    from flowr2a.app.build import load_checkpoint

    path = tmp_path / "last.ckpt"
    hyper_parameters = {"model": {"d_model": 8}, "epochs": 1}
    torch.save(
        {"hyper_parameters": hyper_parameters, "state_dict": {}, "pytorch-lightning_version": "2.6.6"}, path
    )
    with pytest.raises(ValueError, match=r"does not hold a flowr2a planner .*model=default"):
        load_checkpoint(composed(f"+checkpoint={path}"))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_checkpoint(composed(f"+checkpoint={tmp_path / 'none.ckpt'}"))


def test_scoring_nothing_or_nan_poses_names_the_argument():
    from flowr2a.sim.scorer import score
    from flowr2a.world.config import WorldConfig
    from flowr2a.world.generator import generate_log

    with pytest.raises(TypeError, match="scene must be a flowr2a.world.scene.Scene; got NoneType"):
        score(None, np.zeros((1, 8, 3)))
    scene = generate_log(WorldConfig(), 0, "test", 1)[0]
    with pytest.raises(ValueError, match="finite"):
        score(scene, np.full((1, 8, 3), np.nan))


def battery_table() -> str:  # pragma: no cover - the comparison table of the note
    """Every train.py override of the battery, as a Markdown row: what the code on the path does with it."""
    rows = ["| case | outcome |", "|---|---|"]
    for override, _ in RUN_OVERRIDES:
        try:
            train.build(composed("data.root=/tmp/battery_data", override))
            outcome = "accepted"
        except Exception as error:  # the outcome is the error, whatever its type
            outcome = f"{type(error).__name__}: {str(error).splitlines()[0][:110]}"
        rows.append(f"| `{override}` | {outcome.replace('|', '/')} |")
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    print(battery_table())
