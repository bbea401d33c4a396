"""The world statistics' building blocks on hand-built data."""

from __future__ import annotations

import numpy as np

from builders import make_scene, straight_plan
from flowr2a.sim.scorer import score
from flowr2a.sim.world_statistics import (
    StatsConfig,
    constant_velocity_plan,
    count_modes,
    failure_by_progress,
    maneuver_classes,
)


def test_constant_velocity_plan_goes_straight_at_the_current_speed():
    plan = constant_velocity_plan(make_scene(ego_speed=8.0))
    np.testing.assert_allclose(plan[-1], [32.0, 0.0, 0.0])
    np.testing.assert_allclose(np.diff(plan[:, 0]), 0.8)


def test_modes_and_maneuvers_separate_lane_and_stop_choices():
    scene = make_scene(ego_speed=10.0)
    keep = straight_plan(10.0)
    stop = straight_plan(10.0, accel=-4.0)
    t = np.arange(1, 41) * 0.1
    change = np.stack([10 * t, 3.5 * np.clip((t - 0.5) / 2.5, 0, 1), np.zeros(40)], -1)  # one lane to the left
    plans = np.stack([keep, stop, change])
    cfg = StatsConfig()
    good = np.ones(3)
    assert maneuver_classes(scene, plans, good, cfg) == 3  # (lane 0, moving), (lane 0, stopped), (lane +1, moving)
    # endpoint clusters (4 m) merge the lane change (3.5 m aside) with keeping the lane: only 2 modes
    assert count_modes(plans, good, cfg) == 2
    assert maneuver_classes(scene, plans, np.array([1.0, 0.0, 0.0]), cfg) == 1
    r = score(scene, plans)
    assert r.epdms.shape == (3,)


def test_failure_by_progress_bins_by_within_scene_rank():
    records = [{"progress_rank": np.linspace(0, 1, 10), "hard_fail": np.arange(10) >= 5}]
    np.testing.assert_allclose(failure_by_progress(records, 2), [0.0, 1.0])
