"""The planner registry is the one list of planners: every entry's YAML, module and model fulfil the contract,
and the tables that name planners (evaluation, reports, knob split, override checks) come from it."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from conftest import TINY_RUN, composed

from flowr2a.evaluation.evaluate import results_table
from flowr2a.models.planner import BaselinePlanner, Planner
from flowr2a.planners import REGISTRY, by_config_option, check_kind, display_name
from flowr2a.reports.catalogue import PLANNERS, PROPOSALS
from flowr2a.tracking.knobs import MOVED, split_knobs
from flowr2a.training.planner_module import PlannerModule
from flowr2a.training.planners import check_overrides, load_planner, planner_class, planner_module

ENTRIES = list(REGISTRY.values())


@pytest.mark.parametrize("entry", ENTRIES, ids=lambda e: e.kind)
def test_each_entry_builds_a_planner_module_whose_model_keeps_the_contract(entry):
    cfg = composed(*TINY_RUN, f"model={entry.config_option}")
    assert cfg.model.kind == entry.kind  # conf/model/<option>.yaml names its kind
    module = planner_module(cfg)
    assert type(module) is planner_class(entry.kind) is entry.module_class()
    assert isinstance(module, PlannerModule) and isinstance(module.model, Planner)
    assert type(module.model) is entry.model_class()
    assert entry.kind == "flowr2a" or isinstance(module.model, BaselinePlanner)
    assert module.total_epochs == int(cfg.stages.stage1_epochs) + (
        int(cfg.stages.stage2_epochs) if entry.kind == "flowr2a" else 0
    )


@pytest.mark.parametrize("entry", ENTRIES, ids=lambda e: e.kind)
def test_an_entrys_inference_keys_leave_its_training_fingerprint(entry):
    cfg = composed(*TINY_RUN, f"model={entry.config_option}")
    training, inference = split_knobs(cfg)
    for key in entry.inference_keys:
        assert ("model", key, "inference") in MOVED
        assert key not in training["model"] and f"model.{key}" in inference


def test_report_and_result_names_come_from_the_registry():
    assert {e.config_option: e.display_name for e in ENTRIES} == PLANNERS
    assert {e.config_option: e.proposals for e in ENTRIES} == PROPOSALS
    assert list(by_config_option()) == ["default", "transfuser", "hydra_mdp", "diffusiondrive", "ipad"]
    assert display_name("hydra_mdp") == "Hydra-MDP" and display_name("vadv2") == "vadv2"
    metrics = {"selected@all/pdms": 0.5, "anchor/pdms": 0.25}
    assert results_table(metrics, "ipad").splitlines()[2].startswith("| iPad (selected of all) | 0.500 | - |")


def test_a_knob_owned_by_one_planner_is_refused_for_the_others():
    check_overrides("flowr2a", ["sigma=0.02"])
    for entry in ENTRIES[1:]:
        with pytest.raises(ValueError, match=f"sigma=0.02 is a FlowR2A knob; model.kind={entry.kind}"):
            check_overrides(entry.kind, ["sigma=0.02"])
    with pytest.raises(ValueError, match=r"model.kind='vadv2'; allowed: \['diffusiondrive', 'flowr2a'"):
        check_kind("vadv2")


def test_a_baseline_checkpoint_saved_before_the_shared_module_loads_with_its_kind(tmp_path):
    """Checkpoints of the per-baseline module classes hold no `kind`: load_planner supplies it."""
    module = planner_module(composed(*TINY_RUN, "model=transfuser"))
    hyper_parameters = {k: v for k, v in module.hparams.items() if k != "kind"}
    path = tmp_path / "last.ckpt"
    torch.save({"hyper_parameters": hyper_parameters, "state_dict": module.state_dict(),
                "pytorch-lightning_version": L.__version__}, path)  # fmt: skip
    loaded = load_planner("transfuser", path)
    assert loaded.kind == "transfuser" and type(loaded.model) is type(module.model)
    for key, value in module.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value)
    with pytest.raises(ValueError, match="a baseline module needs its baseline's model.kind"):
        planner_class("transfuser").load_from_checkpoint(path, map_location="cpu")
