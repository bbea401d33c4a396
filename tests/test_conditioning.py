"""Conditioning fidelity: the sweep's points, the calibration statistics on records of known shape, and
conditioning.py on the session's tiny run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import TINY_RUN, composed, run_script

from flowr2a.config_utils import plain
from flowr2a.evaluation.conditioning import (
    ArraySweep,
    ConditioningConfig,
    FidelityRecords,
    Point,
    requested_array,
    sweep_points,
)
from flowr2a.models.reward_encoder import RewardVariant
from flowr2a.reports.conditioning import calibrations, comparison_table, read_records
from flowr2a.sim.config import ScorerConfig
from flowr2a.training.planners import planner_module

SIM = ScorerConfig()


def variant(name: str = "per_timestep") -> RewardVariant:
    return RewardVariant.from_dict(plain(composed(f"reward={name}"), "reward"))


def test_the_sweep_requests_every_class_score_and_array_profile_at_each_t_init():
    points, values = sweep_points(variant(), ConditioningConfig(rewards=("nc", "ttc_time", "pdm_score")), SIM)
    requested = {(p.reward, p.t_init): [] for p in points}
    for p in points:
        requested[(p.reward, p.t_init)].append(p.label)
    assert requested[("nc", 0.0)] == ["0", "0.5", "1"]  # NC = 0 (an at-fault collision) is requested too
    assert requested[("ttc_time", 0.7)] == ["from 0.5 s", "from 1 s", "from 2 s", "from 3 s", "none"]
    assert requested[("pdm_score", 0.0)] == ["0", "0.2", "0.4", "0.6", "0.8", "1"]
    assert len(points) == len(values) == 2 * (3 + 5 + 6)


def test_requested_arrays_are_the_arrays_the_simulator_labels():
    spec = variant().spec("ttc_time")
    contact = requested_array(spec, ArraySweep("contact", (2.1,)), 2.1, SIM)  # the contact at step 21 (2.1 s)
    expected = [1.5] * 8 + [1.2] * 3 + [0.9] * 3 + [0.6] * 3 + [0.3] * 3 + [0.0] * 20  # a label of our store
    assert contact == pytest.approx(np.array(expected))
    assert requested_array(spec, ArraySweep("contact", (None,)), None, SIM) == pytest.approx(np.full(40, 1.5))
    area = requested_array(variant().spec("ego_area"), ArraySweep("flagged_from", (2.0,)), 2.0, SIM)
    assert (
        area.shape == (8, 2)
        and area[:, 0].tolist() == [0, 0, 0, 1, 1, 1, 1, 1]
        and (area[:, 1] == area[:, 0]).all()
    )


def test_bad_sweeps_name_the_value():
    with pytest.raises(ValueError, match=r"conditioning.rewards names \['dac'\], not in reward variant"):
        ConditioningConfig(rewards=("dac",)).swept(variant())
    with pytest.raises(ValueError, match=r"no requested values for \['ego_area'\]"):
        ConditioningConfig(arrays={"ttc_time": ArraySweep("contact", (1.0,))}).swept(variant())
    with pytest.raises(ValueError, match="profile='ramp'"):
        ConditioningConfig(arrays={"ttc_time": {"profile": "ramp", "values": [1.0]}})
    with pytest.raises(ValueError, match=r"t_init=\[1.0\]"):
        ConditioningConfig(t_init=(1.0,))
    with pytest.raises(ValueError, match="split='holdout'"):
        ConditioningConfig(split="holdout")


def records_of(achieved_of, values=(0.0, 0.5, 1.0), scenes=40, proposals=3, seed=0) -> FidelityRecords:
    """Records of one reward swept over `values`, each proposal achieving achieved_of(requested, noise)."""
    rng = np.random.default_rng(seed)
    points = [Point("nc", v, 0.0, f"{v:g}") for v in values]
    noise = rng.normal(size=(len(values), scenes, proposals))
    achieved = np.stack([achieved_of(v, noise[i]) for i, v in enumerate(values)])
    return FidelityRecords(
        "per_timestep", points, achieved, {"pdm_score": achieved.copy(), "ep": achieved.copy()}
    )


def test_a_decoder_that_follows_its_condition_has_slope_one_and_one_that_ignores_it_slope_zero():
    (follows,) = calibrations(records_of(lambda v, noise: v + 0.0 * noise))
    assert follows.slope == pytest.approx(1.0) and follows.r2 == pytest.approx(1.0)
    assert follows.achieved == pytest.approx((0.0, 0.5, 1.0))
    (ignores,) = calibrations(records_of(lambda v, noise: 0.7 + 0.1 * noise))
    assert abs(ignores.slope) < 0.1 and ignores.r2 < 0.02
    assert ignores.slope_ci[0] < 0 < ignores.slope_ci[1]  # the CI of a zero response holds 0
    (half,) = calibrations(records_of(lambda v, noise: 0.2 + 0.5 * v + 0.1 * noise))
    assert half.slope_ci[0] < 0.5 < half.slope_ci[1] and half.slope_ci[1] - half.slope_ci[0] < 0.1
    low, high = half.achieved_ci[1]
    assert low < half.achieved[1] < high


def test_models_side_by_side_show_each_ones_slope():
    table = comparison_table({"follows": records_of(lambda v, noise: v + 0.0 * noise),
                              "ignores": records_of(lambda v, noise: 0.7 + 0.1 * noise)}, 0.0)  # fmt: skip
    header, _, row, mean = table.strip().splitlines()[2:]
    assert header == "| reward | follows | ignores |"
    assert row.startswith("| nc | 1.000 [1.000, 1.000] | ") and mean.startswith("| mean | 1.000 | ")


def test_requested_values_enter_the_condition_and_are_guided():
    model = planner_module(composed()).model
    target = torch.full((2, 3), 0.95)
    countdown = torch.linspace(1.5, 0.0, 40)
    values, null = model.guided_rewards(target, model.variant.guided, {"ep_safe": 0.2, "ttc_time": countdown})
    names = model.variant.names
    assert not null[..., names.index("ep_safe")].any()  # not in r_high's subset, but requested: guided
    assert values["ep_safe"].unique().tolist() == [pytest.approx(0.2)]
    assert values["ttc_time"].shape == (2, 3, 40) and torch.equal(values["ttc_time"][1, 2], countdown)
    assert null[..., names.index("ddc")].all()  # neither guided nor requested: null
    with pytest.raises(ValueError, match=r"requested rewards \['dac'\]"):
        model.guided_rewards(target, model.variant.guided, {"dac": 1.0})


def test_conditioning_report_of_the_tiny_run(tiny_run, tmp_path):
    base = [f"data.root={tiny_run.data}", *TINY_RUN, f"checkpoint={tiny_run.checkpoint}", f"report.dir={tmp_path}",
            "conditioning.proposals=2", "conditioning.t_init=[0.0]", "conditioning.batch_size=2"]  # fmt: skip
    result = run_script("conditioning.py", *base, "conditioning.rewards=[nc,ttc_time,pdm_score]",
                        f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    records = read_records(tmp_path / "per_timestep.npz")
    assert records.achieved.shape == (3 + 5 + 6, 4, 2)  # points x the 4 test scenes x 2 proposals
    nc = [i for i, p in enumerate(records.points) if p.reward == "nc"]
    ttc = [i for i, p in enumerate(records.points) if p.reward == "ttc_time"]
    assert set(np.unique(records.achieved[nc])) <= {0.0, 0.5, 1.0}
    assert records.achieved[ttc].min() >= 0.0 and records.achieved[ttc].max() <= 1.5 + 1e-6
    assert ((records.outcomes["pdm_score"] >= 0) & (records.outcomes["pdm_score"] <= 1)).all()
    assert records.condition_use["flow_given_r"] > 0 and records.condition_use["flow_null_r"] > 0
    table = (tmp_path / "per_timestep.md").read_text()
    assert "the condition explains" in table
    assert (
        table.count("\n| ") == 3 + 1 and "| ttc_time | 0 | from 0.5 s -> " in table
    )  # header + a row per reward
    assert (tmp_path / "per_timestep.png").stat().st_size > 10_000
    before = (tmp_path / "per_timestep.npz").read_bytes()
    fewer = run_script(
        "conditioning.py", *base, "conditioning.num_scenes=2", f"hydra.run.dir={tmp_path / 'r2'}"
    )
    assert fewer.returncode != 0 and "holds 4 scenes" in fewer.stderr
    assert (tmp_path / "per_timestep.npz").read_bytes() == before  # nothing replaced
    bad = run_script(
        "conditioning.py", *base, "conditioning.rewards=[dac]", f"hydra.run.dir={tmp_path / 'r3'}"
    )
    assert bad.returncode != 0 and "not in reward variant 'per_timestep'" in bad.stderr
