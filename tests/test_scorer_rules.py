"""Every NAVSIM rule on a hand-built scene, checked against BOTH scorers (batched and reference)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from builders import EGO_Y, GENERIC, VEHICLE, constant_velocity, make_scene, rect, straight_plan
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference import score_reference
from flowr2a.sim.scorer import lane_keeping, score
from flowr2a.world.road_map import MapLayer

SCORERS = {"batched": score, "reference": score_reference}
KERB_LANES = [
    ("lane_right", rect(-60, 200, -6, -3.5)),
    ("lane_left", rect(-60, 200, -3.5, 0)),
    ("lane_kerb", rect(-60, 200, -7, -6)),
]


@pytest.fixture(params=sorted(SCORERS))
def scorer(request):
    return SCORERS[request.param]


def one(result, name):
    return float(getattr(result, name)[0])


def test_rear_end_is_at_fault(scorer):
    lead = {"type": VEHICLE, "states": constant_velocity(25.0, EGO_Y, vx=3.0)}
    braking_human = straight_plan(
        10.0, accel=-3.0
    )  # (a human who crashes too would be forgiven by the filter)
    r = scorer(make_scene([lead], human=braking_human), straight_plan(10.0)[None])
    # front bumper 10 t + 4.049 meets the lead's rear 22.75 + 3 t at t = 2.67 s -> step 27
    assert one(r, "nc") == 0.0 and int(r.collision_step[0]) == 27
    assert one(r, "ttc") == 0.0 and 0 <= int(r.ttc_step[0]) < 27
    assert one(r, "pdms") == 0.0 and one(r, "epdms") == 0.0


def test_hit_from_behind_is_not_at_fault(scorer):
    follower = {"type": VEHICLE, "states": constant_velocity(-12.0, EGO_Y, vx=16.0)}
    r = scorer(make_scene([follower]), straight_plan(10.0)[None])
    assert one(r, "nc") == 1.0 and int(r.collision_step[0]) == -1


def _side_car():
    """A car driving at the ego from its left side, perpendicular, while the ego creeps at 0.5 m/s."""
    return {"type": VEHICLE, "states": constant_velocity(1.0, 3.0, vy=-2.0, heading=-np.pi / 2)}


def test_lateral_contact_at_fault_only_on_multiple_lanes(scorer):
    single = scorer(make_scene([_side_car()], ego_speed=0.5), straight_plan(0.5)[None])
    assert one(single, "nc") == 1.0
    multiple = scorer(make_scene([_side_car()], ego_speed=0.5, lanes=KERB_LANES), straight_plan(0.5)[None])
    assert one(multiple, "nc") == 0.0
    # TTC: the side hit is not "ahead" (> 30 deg), so it only counts on multiple lanes
    assert one(single, "ttc") == 1.0 and one(multiple, "ttc") == 0.0


def test_static_object_gives_half(scorer):
    debris = {"type": GENERIC, "states": constant_velocity(30.0, EGO_Y), "length": 1.0, "width": 1.0}
    r = scorer(make_scene([debris]), straight_plan(10.0)[None])
    assert one(r, "nc") == 0.5
    assert one(r, "pdms") == 0.5 * (5 * one(r, "ep_v1") + 5 * one(r, "ttc_v1") + 2 * one(r, "c")) / 12


def test_stopped_ego_is_not_at_fault_and_skips_ttc(scorer):
    reversing = {"type": VEHICLE, "states": constant_velocity(12.0, EGO_Y, vx=-2.0)}
    r = scorer(make_scene([reversing], ego_speed=0.0), np.zeros((1, 40, 3)))
    assert float(np.abs(r.states[0, :, 3]).max()) < 0.05
    assert one(r, "nc") == 1.0 and one(r, "ttc") == 1.0 and one(r, "ttc_v1") == 1.0


def _teleporting_car(with_first_contact: bool):
    t = np.arange(61) * 0.1
    states = np.zeros((61, 5))
    valid = np.zeros(61, dtype=bool)
    states[:, 3] = 10.0
    if with_first_contact:  # steps 10-12: brushing the ego's left side in its own lane (not at fault)
        states[10:13, 0], states[10:13, 1] = 1.0 + 10 * t[10:13], -3.3
        valid[10:13] = True
    states[25:31, 0], states[25:31, 1] = 10 * t[25:31] + 4.049 + 2.25 - 0.3, EGO_Y  # on the front bumper
    valid[25:31] = True
    return {"type": VEHICLE, "states": states, "valid": valid}


def test_later_contacts_with_an_ignored_track_do_not_count(scorer):
    ignored = scorer(make_scene([_teleporting_car(True)]), straight_plan(10.0)[None])
    assert one(ignored, "nc") == 1.0
    fresh = scorer(make_scene([_teleporting_car(False)]), straight_plan(10.0)[None])
    assert one(fresh, "nc") == 0.0 and int(fresh.collision_step[0]) == 25


@pytest.mark.parametrize("ego_y, dac", [(-5.85, 1.0), (-5.86, 0.0)])
def test_one_corner_outside_the_drivable_area(scorer, ego_y, dac):
    # the right corners sit at ego_y - 1.1485 against the road edge at y = -7
    r = scorer(make_scene(ego_y=ego_y), straight_plan(10.0)[None])
    assert one(r, "dac") == dac
    assert bool(r.ego_area[0, :, 0].all()) == (dac == 0.0)


@pytest.mark.parametrize("speed, ddc", [(1.5, 1.0), (4.0, 0.5), (7.0, 0.0)])
def test_oncoming_progress_thresholds_and_intersection_exemption(scorer, speed, ddc):
    # in the oncoming lane, 1.1 s of window at constant speed gives 1.65 m / 4.4 m / 7.7 m
    r = scorer(make_scene(ego_speed=speed, ego_y=1.75), straight_plan(speed)[None])
    assert one(r, "ddc") == ddc and one(r, "ddc_v1") == ddc
    assert bool(r.ego_area[0, :, 1].all())
    junction = [("junction", MapLayer.INTERSECTION, rect(-20, 60, -7, 3.5), False)]
    r = scorer(make_scene(ego_speed=speed, ego_y=1.75, extra=junction), straight_plan(speed)[None])
    assert one(r, "ddc") == 1.0 and one(r, "ddc_v1") == ddc


@pytest.mark.parametrize(
    "red_steps, on_route, tlc",
    [(slice(0, 61), True, 0.0), (slice(0, 21), True, 1.0), (slice(0, 61), False, 1.0)],
)
def test_red_light(scorer, red_steps, on_route, tlc):
    connector = [("conn_red", MapLayer.LANE_CONNECTOR, rect(30, 34, -7, -3.5), on_route)]
    r = scorer(make_scene(extra=connector, red={"conn_red": red_steps}), straight_plan(10.0)[None])
    assert one(r, "tlc") == tlc and one(r, "nc") == 1.0  # red lights are no obstacles for NC


@pytest.mark.parametrize(
    "offset, junction_end, lk", [(0.6, None, 0.0), (0.4, None, 1.0), (0.6, 31.9, 0.0), (0.6, 32.9, 1.0)]
)
def test_lane_keeping_counter_and_intersection_skip(scorer, offset, junction_end, lk):
    # centre x = 10 t + 1.461: [11, 31.9] covers steps 10..30 (10 + 10 steps off the line remain: fail),
    # [11, 32.9] covers 10..31 (10 + 9 remain: pass) -- intersection steps neither count nor reset.
    extra = (
        []
        if junction_end is None
        else [("junction", MapLayer.INTERSECTION, rect(11, junction_end, -7, 3.5), False)]
    )
    r = scorer(make_scene(ego_y=EGO_Y + offset, extra=extra), straight_plan(10.0)[None])
    assert one(r, "lk") == lk


def test_lane_keeping_needs_twenty_consecutive_steps():
    config = ScorerConfig()
    off = np.zeros((3, 41), dtype=bool)
    off[0, 5:25] = True  # 20 in a row: fail
    off[1, 5:24] = True  # 19: pass
    off[2, 5:24] = True
    off[2, 25:26] = True  # a break resets the counter
    assert lane_keeping(off, np.zeros_like(off), config).tolist() == [0.0, 1.0, 1.0]


def test_comfort_bounds(scorer):
    t = np.arange(1, 41) * 0.1
    heading = 0.15 * 10 * t  # curvature 0.15 at 10 m/s: yaw rate 1.5 rad/s > 0.95
    sharp = np.stack([np.sin(heading) / 0.15, (1 - np.cos(heading)) / 0.15, heading], -1)
    plans = np.stack(
        [straight_plan(10.0), straight_plan(10.0, accel=-1.5), sharp, straight_plan(10.0, accel=-5.0)]
    )
    r = scorer(make_scene(), plans)
    assert r.c[:3].tolist() == [1.0, 1.0, 0.0]
    assert r.hc.tolist() == [1.0, 1.0, 0.0, 0.0]  # -5 m/s^2 breaks the -4.05 bound of HC's filters
    accelerating_history = scorer(make_scene(history_accel=3.0), plans[:1])
    assert one(accelerating_history, "c") == 1.0 and one(accelerating_history, "hc") == 0.0


def test_ttc_step_limit_and_ttc_time(scorer):
    # a static object whose rear is at x = 50: never reached in 4 s, only by projections late
    wall = {"type": GENERIC, "states": constant_velocity(52.0, EGO_Y), "length": 4.0, "width": 2.0}
    r = scorer(make_scene([wall]), straight_plan(10.0)[None])
    assert one(r, "nc") == 1.0
    assert one(r, "ttc") == 1.0 and one(r, "ttc_v1") == 0.0 and int(r.ttc_step[0]) == -1
    ttc_time = r.ttc_time[0]
    np.testing.assert_allclose(ttc_time[:33], 1.5)  # steps 1..33
    np.testing.assert_allclose(ttc_time[[33, 36, 39]], [1.2, 0.9, 0.6], atol=1e-9)  # steps 34, 37, 40


def test_progress_normalisation_and_the_5m_rule(scorer):
    scene = make_scene(ego_speed=10.0)
    ref = scorer(scene, scene.reference_trajectory[None])
    slow = scorer(scene, straight_plan(10.0, accel=-2.5)[None])
    np.testing.assert_allclose(one(slow, "ep"), one(slow, "progress") / one(ref, "progress"), atol=1e-9)
    assert 0.2 < one(slow, "ep") < 0.9
    fast = scorer(scene, straight_plan(10.0, accel=2.0)[None])
    assert one(fast, "ep") == 1.0
    standing = make_scene(ego_speed=1.0, reference=np.zeros((40, 3)))
    crawl = scorer(standing, straight_plan(1.0)[None])  # about 4 m: below the 5 m normaliser threshold
    assert one(crawl, "progress") < 5.0 and one(crawl, "ep") == 1.0 and one(crawl, "ep_v1") == 1.0


def test_batch_normalisation_uses_the_best_of_the_set(scorer):
    scene = make_scene(ego_speed=10.0)
    plans = np.stack([straight_plan(10.0, accel=1.0), straight_plan(10.0, accel=2.0)])
    r = scorer(scene, plans, ScorerConfig(ep_normalisation="batch"))
    np.testing.assert_allclose(r.ep, r.progress / r.progress.max(), atol=1e-9)


def test_human_filter_forgives_what_the_human_fails(scorer):
    t = np.arange(1, 41) * 0.1
    off_road = np.stack([10 * t, -3.0 * np.minimum(t, 1.0), np.zeros(40)], -1)  # 3 m to the right: off road
    on_road_human = scorer(make_scene(), off_road[None])
    off_road_human = scorer(make_scene(human=off_road), off_road[None])
    assert one(on_road_human, "dac") == 0.0 and one(on_road_human, "epdms") == 0.0
    assert one(off_road_human, "dac") == 0.0 and one(off_road_human, "epdms") > 0.3
    assert one(off_road_human, "pdm_score") == 0.0  # the scorer's own column is not filtered


def test_objects_overlapping_the_ego_at_t0_are_removed(scorer):
    stuck = {"type": VEHICLE, "states": constant_velocity(2.0, EGO_Y, vx=10.0)}
    r = scorer(make_scene([stuck]), straight_plan(10.0)[None])
    assert one(r, "nc") == 1.0 and one(r, "ttc") == 1.0
    # v1 keeps it: the front bumper touches it from step 0 on
    assert one(r, "nc_v1") == 0.0 and one(r, "ttc_v1") == 0.0 and one(r, "pdms") == 0.0


def test_extended_comfort_with_the_previous_frame(scorer):
    scene = make_scene()
    plan = straight_plan(10.0)[None]
    first = scorer(scene, plan)
    assert np.isnan(one(first, "ec"))
    np.testing.assert_allclose(one(first, "epdms"), one(first, "pdm_score"))  # EC dropped: /14
    again = scorer(scene, plan, previous_states=first.states)
    assert one(again, "ec") == 1.0 and one(again, "epdms") == 1.0


@pytest.mark.parametrize("num_poses", [8, 40])
def test_straight_constant_speed_is_tracked_exactly(scorer, num_poses):
    r = scorer(make_scene(), straight_plan(10.0, num=num_poses)[None])
    t = np.arange(41) * 0.1
    np.testing.assert_allclose(r.states[0, :, 0], 10 * t, atol=1e-6)
    np.testing.assert_allclose(r.states[0, :, 1], EGO_Y, atol=1e-6)
    np.testing.assert_allclose(r.states[0, :, 3], 10.0, atol=1e-6)


def test_a_stopping_plan_stops(scorer):
    r = scorer(make_scene(), straight_plan(10.0, accel=-3.0)[None])  # plan stops at 16.7 m after 3.3 s
    assert float(r.states[0, -1, 3]) < 0.5
    # the one-step LQR (a = -(10/11)(v - v_ref(t + 1 s))) lags: it stops about 2 m past the plan's stop
    assert 16.7 < float(r.states[0, -1, 0]) < 16.7 + 3.0
    assert (np.diff(r.states[0, :, 0]) > -1e-6).all()  # never drives backwards


def test_config_is_honoured(scorer):
    scene = make_scene(ego_y=EGO_Y + 0.6)
    strict = dataclasses.replace(ScorerConfig(), lane_keeping_deviation=0.7)
    assert one(scorer(scene, straight_plan(10.0)[None]), "lk") == 0.0
    assert one(scorer(scene, straight_plan(10.0)[None], strict), "lk") == 1.0
