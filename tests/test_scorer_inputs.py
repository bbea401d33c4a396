"""Bad input gets a clear error before any work, for both scorers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from builders import make_scene, straight_plan
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference import score_reference
from flowr2a.sim.result import SCALAR_METRICS
from flowr2a.sim.scorer import score, score_sets
from flowr2a.world.road_map import MapLayer

SCORERS = [score, score_reference]


@pytest.mark.parametrize("scorer", SCORERS)
@pytest.mark.parametrize(
    "bad, message",
    [
        (np.full((2, 8, 3), np.nan), "NaN or infinite"),
        (np.full((2, 8, 3), np.inf), "NaN or infinite"),
        (np.zeros((2, 7, 3)), "8|40|\\(P, T, 3\\)"),
        (np.zeros((8, 3)), "batch|\\(P, T, 3\\)|shape"),
        (np.zeros((0, 8, 3)), "empty"),
        (np.full((1, 8, 3), "a"), "numeric|dtype|could not convert"),
    ],
)
def test_bad_trajectories(scorer, bad, message):
    with pytest.raises(ValueError, match=message):
        scorer(make_scene(), bad)


def test_a_scene_without_drivable_area_or_route_is_rejected():
    scene = make_scene()
    rm = scene.road_map
    no_drivable = dataclasses.replace(
        rm,
        polygon_layers=np.where(
            rm.polygon_layers == MapLayer.ROADBLOCK, MapLayer.CROSSWALK, rm.polygon_layers
        ).astype(np.int8),
    )
    with pytest.raises(ValueError, match="no drivable area"):
        score(
            dataclasses.replace(scene, road_map=no_drivable, token="no_drivable"), straight_plan(10.0)[None]
        )
    no_route = dataclasses.replace(rm, route_centerline=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="no route"):
        score(dataclasses.replace(scene, road_map=no_route, token="no_route"), straight_plan(10.0)[None])


def test_bad_scorer_config_is_rejected():
    with pytest.raises(ValueError, match="ep_normalisation"):
        ScorerConfig(ep_normalisation="mean")
    with pytest.raises(ValueError, match="unknown keys \\['lane_keep'\\] in sim"):
        ScorerConfig.from_dict({"lane_keep": 1.0})


def test_previous_states_shape_is_checked():
    with pytest.raises(ValueError, match="previous_states"):
        score(make_scene(), straight_plan(10.0)[None], previous_states=np.zeros((2, 41, 11)))


def test_score_sets_needs_one_previous_state_entry_per_set():
    plan = straight_plan(10.0)[None]
    with pytest.raises(ValueError, match="previous_states has 1 entries for 2 sets"):
        score_sets(make_scene(), [plan, plan], previous_states=[None])


def test_scoring_is_deterministic_and_batch_independent():
    scene = make_scene()
    plans = np.stack([straight_plan(10.0), straight_plan(10.0, accel=-2.0), straight_plan(10.0, y=-1.0)])
    together = score(scene, plans)
    for i in range(3):
        alone = score(scene, plans[i : i + 1])
        assert float(alone.epdms[0]) == float(together.epdms[i])
        np.testing.assert_array_equal(alone.states[0], together.states[i])


def test_scenes_sharing_a_token_are_scored_by_their_own_content():
    """Two scenes with one token but different human futures must not share the human-filter result."""
    scene = make_scene()
    t = np.arange(1, 41) * 0.1
    off_road = np.stack([10 * t, -3.0 * np.minimum(t, 1.0), np.zeros(40)], -1)
    other_human = dataclasses.replace(scene, human_future=off_road)  # same token, same map
    assert float(score(scene, off_road[None]).epdms[0]) == 0.0
    assert float(score(other_human, off_road[None]).epdms[0]) > 0.3  # the human now fails DAC too
    assert float(score(scene, off_road[None]).epdms[0]) == 0.0


@pytest.mark.parametrize("scorer", SCORERS)
def test_a_truncated_log_is_rejected(scorer):
    scene = make_scene()
    short = dataclasses.replace(
        scene,
        object_states=scene.object_states[:45],
        object_valid=scene.object_valid[:45],
        red_lights=scene.red_lights[:45],
        token="short",
    )
    with pytest.raises(ValueError, match="object steps; .*53"):
        scorer(short, straight_plan(10.0)[None])


def test_unsupported_configs_are_rejected():
    from flowr2a.world.config import WorldConfig

    with pytest.raises(ValueError, match="dt=0.2"):
        ScorerConfig.from_dict({"tracker": {"dt": 0.2}})
    with pytest.raises(ValueError, match="ttc_projection_stride"):
        ScorerConfig(ttc_projection_stride=0)
    with pytest.raises(ValueError, match="object_horizon_steps=30"):
        WorldConfig.from_dict({"log": {"object_horizon_steps": 30}})


def test_a_wide_lane_keeping_threshold_works():
    config = dataclasses.replace(ScorerConfig(), lane_keeping_deviation=2.5)
    r = score(make_scene(ego_y=-5.25 + 0.6), straight_plan(10.0)[None], config)
    assert float(r.lk[0]) == 1.0


def test_sets_scored_together_equal_their_own_calls():
    """score_sets simulates several sets in one batch, yet each set's EP normaliser (batch mode), ep_safe
    maximum and human filter are its own: the results equal one score call per set."""
    scene = make_scene()
    sets = [
        np.stack([straight_plan(10.0), straight_plan(14.0), straight_plan(10.0, y=-1.0)]),
        np.stack([straight_plan(6.0, accel=-1.0), straight_plan(12.0)]),
    ]
    for config in (ScorerConfig(), ScorerConfig(ep_normalisation="batch")):
        together = score_sets(scene, sets, config)
        for result, trajectories in zip(together, sets):
            alone = score(scene, trajectories, config)
            for name in SCALAR_METRICS:
                np.testing.assert_array_equal(getattr(result, name), getattr(alone, name), err_msg=name)
            np.testing.assert_array_equal(result.states, alone.states)
        assert together[0].ep_safe.max() == 1.0 and together[1].ep_safe.max() == 1.0  # normalised per set
