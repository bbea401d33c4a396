"""Evaluation of proposals: selection among the first k, mean/std over proposals, oracle, scene means."""

import numpy as np
import pytest

from flowr2a.evaluation.proposal_metrics import (
    EvaluationConfig,
    mean_over_scenes,
    scene_metrics,
    trajectory_metrics,
)
from flowr2a.sim.reference_planner import planned_log
from flowr2a.sim.scorer import score
from flowr2a.world.config import WorldConfig


@pytest.fixture(scope="module")
def scene():
    return planned_log(WorldConfig(), 0, "test", 1)[0]


def test_selection_follows_the_selector_among_the_first_k(scene):
    proposals = np.stack(
        [scene.human_poses, scene.human_poses * 0.5, scene.human_poses * 0.0, scene.human_poses]
    )
    selector = np.array([0.1, 0.9, 0.2, 0.95])  # best among the first 1: #0, first 4: #3 (N = 4 = all)
    reference = score(scene, proposals)
    metrics = scene_metrics(scene, proposals, selector, EvaluationConfig(proposal_counts=(1, 2)))
    assert metrics["selected@1/pdms"] == pytest.approx(reference.pdms[0])
    assert metrics["selected@2/pdms"] == pytest.approx(reference.pdms[1])
    assert metrics["selected@all/epdms"] == pytest.approx(reference.epdms[3])
    assert metrics["proposals/pdms_mean"] == pytest.approx(reference.pdms.mean())
    assert metrics["proposals/pdms_std"] == pytest.approx(reference.pdms.std())
    assert metrics["oracle/pdms"] == pytest.approx(reference.pdms.max())
    assert "selected@4/pdms" not in metrics  # k >= N is the "all" column
    pick = reference.pdms[3]  # the selector's pick among all: its PDMS ranks among the other three
    below, ties = np.sum(reference.pdms < pick), np.sum(reference.pdms == pick) - 1
    assert metrics["selector/pick_rank"] == pytest.approx((below + ties / 2) / 3)
    assert metrics["selector/pick_is_best"] == float(pick == reference.pdms.max())


def test_the_selector_rank_of_a_pick_is_its_share_of_worse_proposals():
    from flowr2a.evaluation.proposal_metrics import selector_ranking

    pdms = np.array([0.2, 0.9, 0.5, 0.9])
    assert selector_ranking(pdms, 1) == {"selector/pick_is_best": 1.0, "selector/pick_rank": (2 + 0.5) / 3}
    assert selector_ranking(pdms, 0) == {"selector/pick_is_best": 0.0, "selector/pick_rank": 0.0}
    assert selector_ranking(np.array([0.4]), 0)["selector/pick_rank"] == 1.0  # one proposal: nothing to rank


def test_single_trajectory_and_scene_means(scene):
    one = trajectory_metrics(scene, scene.human_poses)
    assert one["pdms"] == pytest.approx(float(score(scene, scene.human_poses[None]).pdms[0]))
    assert mean_over_scenes([{"a": 1.0}, {"a": 3.0}]) == {"a": 2.0}
    with pytest.raises(ValueError, match=r"\['b'\]"):
        mean_over_scenes([{"a": 1.0}, {"a": 3.0, "b": 1.0}])


def test_bad_inputs_are_named(scene):
    with pytest.raises(ValueError, match="proposal_counts=\\[0\\]"):
        EvaluationConfig(proposal_counts=(0,))
    with pytest.raises(ValueError, match="must be \\(N, T, 3\\) and \\(N,\\)"):
        scene_metrics(scene, np.zeros((3, 8, 3)), np.zeros(2), EvaluationConfig())
