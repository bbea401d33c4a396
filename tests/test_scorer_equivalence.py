"""The batched scorer gives the reference scorer's numbers on generated scenes (the oracle test).

Discrete metrics must be identical, continuous ones within 1e-5. The default run covers 24 scenes with 12
trajectories each; `-m slow` runs 50 scenes x 300 trajectories.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from flowr2a.sim.motion_primitives import motion_primitives
from flowr2a.sim.reference import score_reference
from flowr2a.sim.reference_planner import planned_log
from flowr2a.sim.result import SCALAR_METRICS
from flowr2a.sim.scorer import score
from flowr2a.world.config import WorldConfig

CONTINUOUS = {"progress", "ep", "ep_v1", "ep_safe", "pdms", "pdm_score", "epdms"}
NUM_LOGS_FAST = 12  # two frames of each: 24 scenes (the default suite)
NUM_LOGS_LARGE = 25  # 50 scenes (the slow suite)


def generated_scenes(num_logs: int) -> list:
    out = []
    for log_index in range(num_logs):
        frames = planned_log(WorldConfig(), 7, "test", log_index)
        out += [frames[0], frames[2]]
    return out


@pytest.fixture(scope="module")
def scenes():
    return generated_scenes(NUM_LOGS_FAST)


def trajectory_set(scene, num: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    human = scene.human_future
    perturbed = human[None] + rng.normal(0.0, 0.4, (4, 40, 3)) * np.array([1.0, 1.0, 0.02])
    primitives = motion_primitives(float(scene.ego_state[3]), num - 6, seed)
    return np.concatenate([human[None], scene.reference_trajectory[None], perturbed, primitives])


def assert_same(scene, batched, reference):
    for name in SCALAR_METRICS:
        a, b = getattr(batched, name), getattr(reference, name)
        if name in CONTINUOUS:
            np.testing.assert_allclose(a, b, atol=1e-5, err_msg=f"{name} in scene {scene.token}")
        else:
            np.testing.assert_array_equal(a, b, err_msg=f"{name} in scene {scene.token}")
    np.testing.assert_allclose(
        batched.ttc_time, reference.ttc_time, atol=1e-9, err_msg=f"ttc_time in {scene.token}"
    )
    np.testing.assert_array_equal(batched.ego_area, reference.ego_area, err_msg=f"ego_area in {scene.token}")
    np.testing.assert_allclose(
        batched.states, reference.states, atol=1e-6, err_msg=f"states in {scene.token}"
    )


def _check(scenes, num):
    sets = [trajectory_set(scene, num, i) for i, scene in enumerate(scenes)]
    # The reference scorer is the slow part: its scenes are scored on every core (independent calls).
    with ProcessPoolExecutor(os.cpu_count(), mp_context=multiprocessing.get_context("spawn")) as pool:
        references = list(pool.map(score_reference, scenes, sets))
    for scene, trajectories, reference in zip(scenes, sets, references):
        assert_same(scene, score(scene, trajectories), reference)
    assert {scene.scene_type for scene in scenes} == {
        "straight",
        "curve",
        "intersection_4way",
        "intersection_t",
    }


def test_batched_equals_reference_on_generated_scenes(scenes):
    _check(scenes, 12)


@pytest.mark.slow
def test_batched_equals_reference_on_generated_scenes_large():
    _check(generated_scenes(NUM_LOGS_LARGE), 300)


def test_the_set_exercises_the_rules(scenes):
    """The comparison is only meaningful if hard constraints actually fail in it."""
    fails = {name: 0 for name in ("nc", "dac", "ddc", "tlc", "ttc")}
    for i, scene in enumerate(scenes):
        r = score(scene, trajectory_set(scene, 128, i))
        for name in fails:
            fails[name] += int((getattr(r, name) < 1).sum())
    assert all(count > 0 for count in fails.values()), fails
