"""Bad input gets a clear error before any work, for both scorers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from builders import make_scene, straight_plan
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference import score_reference
from flowr2a.sim.scorer import score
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


def test_scoring_is_deterministic_and_batch_independent():
    scene = make_scene()
    plans = np.stack([straight_plan(10.0), straight_plan(10.0, accel=-2.0), straight_plan(10.0, y=-1.0)])
    together = score(scene, plans)
    for i in range(3):
        alone = score(scene, plans[i : i + 1])
        assert float(alone.epdms[0]) == float(together.epdms[i])
        np.testing.assert_array_equal(alone.states[0], together.states[i])
