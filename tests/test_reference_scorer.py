"""Hand-built scenes for the reference (oracle) simulator and PDM scorer in flowr2a.sim.reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference import score_reference, simulate_reference
from flowr2a.world.road_map import MapLayer, RoadMap, pack_ragged
from flowr2a.world.scene import ObjectType, Scene

SPEED = 10.0  # m/s, ego speed at t0
LANE_Y = -1.75  # centre of the right lane; the ego rear axle starts at (0, LANE_Y), heading 0
NUM_OBJECT_STEPS = 54


def _rect(x0, x1, y0, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def straight_road() -> RoadMap:
    """One ROADBLOCK (x in [-50, 200], y in [-3.5, 3.5]) with two same-direction LANE polygons."""
    polygons = [_rect(-50, 200, -3.5, 3.5), _rect(-50, 200, -3.5, 0.0), _rect(-50, 200, 0.0, 3.5)]
    centerlines = [
        np.zeros((0, 2)),
        np.array([[-50.0, LANE_Y], [200.0, LANE_Y]]),
        np.array([[-50.0, 1.75], [200.0, 1.75]]),
    ]
    vertices, offsets = pack_ragged(polygons)
    cl_vertices, cl_offsets = pack_ragged(centerlines)
    return RoadMap(
        polygon_ids=("roadblock", "lane_right", "lane_left"),
        polygon_layers=np.array([MapLayer.ROADBLOCK, MapLayer.LANE, MapLayer.LANE], dtype=np.int8),
        polygon_on_route=np.array([False, True, True]),
        polygon_vertices=vertices,
        polygon_offsets=offsets,
        centerline_vertices=cl_vertices,
        centerline_offsets=cl_offsets,
        speed_limits=np.array([0.0, 15.0, 15.0]),
        route_centerline=np.array([[-50.0, LANE_Y], [200.0, LANE_Y]]),
    )


def constant_speed_poses(num: int = 8, speed: float = SPEED) -> np.ndarray:
    t = np.arange(1, num + 1) * (4.0 / num)
    return np.stack([speed * t, np.zeros(num), np.zeros(num)], axis=-1)


def make_scene(objects=()) -> Scene:
    """objects: iterable of dicts with type, x, y, vx (constant velocity along x), length, width."""
    road_map = straight_road()
    k = len(objects)
    steps = np.arange(NUM_OBJECT_STEPS) * 0.1
    object_states = np.zeros((NUM_OBJECT_STEPS, k, 5))
    sizes = np.zeros((k, 3))
    types = np.zeros(k, dtype=np.int8)
    for i, obj in enumerate(objects):
        vx = obj.get("vx", 0.0)
        object_states[:, i, 0] = obj["x"] + vx * steps
        object_states[:, i, 1] = obj["y"]
        object_states[:, i, 3] = vx
        sizes[i] = (obj.get("length", 4.5), obj.get("width", 2.0), 1.5)
        types[i] = obj["type"]
    past_t = np.arange(-15, 1) * 0.1
    ego_past = np.zeros((16, 7))
    ego_past[:, 0] = SPEED * past_t
    ego_past[:, 1] = LANE_Y
    ego_past[:, 3] = SPEED
    human_future = np.zeros((40, 3))
    human_future[:, 0] = SPEED * np.arange(1, 41) * 0.1
    object_history = np.repeat(object_states[:1], 16, axis=0)
    return Scene(
        token="test",
        log_token="log",
        frame_index=0,
        previous_token=None,
        scene_type="test",
        road_map=road_map,
        ego_state=ego_past[-1].copy(),
        ego_history=ego_past[[0, 5, 10, 15]].copy(),
        ego_past=ego_past,
        human_future=human_future,
        command=1,
        object_track_ids=tuple(f"track_{i}" for i in range(k)),
        object_types=types,
        object_sizes=sizes,
        object_states=object_states,
        object_valid=np.ones((NUM_OBJECT_STEPS, k), dtype=bool),
        object_history=object_history,
        object_history_valid=np.ones((16, k), dtype=bool),
        red_lights=np.zeros((NUM_OBJECT_STEPS, road_map.num_polygons), dtype=bool),
        red_lights_history=np.zeros((16, road_map.num_polygons), dtype=bool),
        reference_trajectory=human_future.copy(),
        seed=0,
    )


# ------------------------------------------------------------------------------------------- simulation
@pytest.mark.parametrize("num_poses", [8, 40])
def test_straight_constant_speed_is_tracked_exactly(num_poses):
    scene = make_scene()
    poses = constant_speed_poses(num_poses)
    states = simulate_reference(scene, poses, ScorerConfig())
    assert states.shape == (41, 11)
    t = np.arange(41) * 0.1
    np.testing.assert_allclose(states[:, 0], SPEED * t, atol=1e-6)
    np.testing.assert_allclose(states[:, 1], LANE_Y, atol=1e-6)
    np.testing.assert_allclose(states[:, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(states[:, 3], SPEED, atol=1e-6)
    np.testing.assert_allclose(states[:, 4:], 0.0, atol=1e-6)
    # the 0.5 s knots are reproduced exactly in the global frame
    np.testing.assert_allclose(states[5::5, 0], poses[4::5, 0] if num_poses == 40 else poses[:, 0], atol=1e-6)


def test_stop_and_curve_match_spec_sanity_numbers():
    """docs/scoring.md §1.6 sanity numbers of an independent re-implementation.

    'Stop at 15 m' from 10 m/s: the spec quotes 14.75 m and 0.15 m/s. The rear axle here ends at 15.88 m and
    0.158 m/s; 15.88 - 1.127 (rear length) = 14.75, so the spec's position is apparently not the rear axle.
    30 m-radius curve at 8 m/s: ends about 0.6 m behind and inside the reference.
    """
    cfg = ScorerConfig()
    scene = make_scene()
    t = np.arange(1, 9) * 0.5
    poses = np.stack([np.minimum(SPEED * t, 15.0), np.zeros(8), np.zeros(8)], axis=-1)
    states = simulate_reference(scene, poses, cfg)
    assert 14.75 < states[-1, 0] < 16.0
    assert states[-1, 0] - cfg.vehicle.rear_length == pytest.approx(14.75, abs=0.01)
    assert states[-1, 3] == pytest.approx(0.15, abs=0.02)

    radius, speed = 30.0, 8.0
    ego_state = scene.ego_state.copy()
    ego_state[3] = speed
    scene = dataclasses.replace(scene, ego_state=ego_state)
    theta = speed * t / radius
    poses = np.stack([radius * np.sin(theta), radius * (1 - np.cos(theta)), theta], axis=-1)
    states = simulate_reference(scene, poses, cfg)
    end = scene.poses_to_global(poses[-1])
    gap = states[-1, :2] - end[:2]
    along = gap[0] * np.cos(end[2]) + gap[1] * np.sin(end[2])
    inside = -gap[0] * np.sin(end[2]) + gap[1] * np.cos(end[2])  # left curve: inside = left
    assert along < 0 and inside > 0
    assert np.hypot(along, inside) == pytest.approx(0.6, abs=0.1)


# ---------------------------------------------------------------------------------------------- scoring
def test_straight_plan_scores_clean():
    scene = make_scene()
    result = score_reference(scene, constant_speed_poses()[None])
    assert result.nc[0] == 1.0 and result.dac[0] == 1.0
    assert result.ddc[0] == 1.0 and result.tlc[0] == 1.0 and result.ttc[0] == 1.0
    assert result.lk[0] == 1.0 and result.c[0] == 1.0 and result.hc[0] == 1.0
    assert result.collision_step[0] == -1 and result.ttc_step[0] == -1
    assert result.ep[0] == pytest.approx(1.0)
    assert result.progress[0] == pytest.approx(40.0, abs=1e-6)
    assert np.isnan(result.ec[0])
    assert result.pdm_score[0] == pytest.approx(1.0) and result.epdms[0] == pytest.approx(1.0)
    assert result.pdms[0] == pytest.approx(1.0)
    assert result.states.shape == (1, 41, 11) and result.ttc_time.shape == (1, 40)
    assert np.all(result.ttc_time == 1.5) and not result.ego_area.any()


def test_swerve_off_road_fails_dac():
    scene = make_scene()
    poses = constant_speed_poses()
    poses[:, 1] = -np.linspace(0.5, 10.0, 8)  # drift right, far past the road edge at y = -3.5
    poses[:, 2] = -0.2
    result = score_reference(scene, np.stack([constant_speed_poses(), poses]))
    assert result.dac[0] == 1.0
    assert result.dac[1] == 0.0
    assert result.pdm_score[1] == 0.0
    assert result.ego_area[1, -1, 0]  # non-drivable at 4.0 s


def test_rear_end_into_slower_lead_vehicle():
    # Lead (length 5) centre at x = 20, 3 m/s; ego front bumper at 4.049 + 10 t, lead rear at 17.5 + 3 t.
    # First overlap of the simulated states: step 20 (24.049 > 23.5), step 19 still clear (23.049 < 23.2).
    lead = {"type": ObjectType.VEHICLE, "x": 20.0, "y": LANE_Y, "vx": 3.0, "length": 5.0, "width": 2.0}
    scene = make_scene([lead])
    result = score_reference(scene, constant_speed_poses()[None])
    assert result.nc[0] == 0.0
    assert result.collision_step[0] == 20
    assert result.ttc[0] == 0.0
    assert 0 <= result.ttc_step[0] < 20
    assert result.pdm_score[0] == 0.0 and result.ep_safe[0] == 0.0


def test_parked_static_object_gives_half_nc():
    # 1 m box centred at x = 30: first contact when 4.049 + s > 29.5, i.e. step 26.
    cone = {"type": ObjectType.GENERIC_OBJECT, "x": 30.0, "y": LANE_Y, "length": 1.0, "width": 1.0}
    scene = make_scene([cone])
    result = score_reference(scene, constant_speed_poses()[None])
    assert result.nc[0] == 0.5
    assert result.collision_step[0] == 26


def test_follower_hitting_ego_from_behind_is_not_at_fault():
    follower = {"type": ObjectType.VEHICLE, "x": -10.0, "y": LANE_Y, "vx": 14.0, "length": 4.5, "width": 2.0}
    scene = make_scene([follower])
    result = score_reference(scene, constant_speed_poses()[None])
    assert result.nc[0] == 1.0 and result.collision_step[0] == -1


def test_object_overlapping_ego_at_t0_is_removed():
    parked = {"type": ObjectType.VEHICLE, "x": 1.0, "y": LANE_Y, "length": 4.5, "width": 2.0}
    scene = make_scene([parked])
    result = score_reference(scene, constant_speed_poses()[None])
    assert result.nc[0] == 1.0 and result.ttc[0] == 1.0


def test_bad_inputs_raise():
    scene = make_scene()
    good = constant_speed_poses()[None]
    with pytest.raises(ValueError, match="NaN"):
        bad = good.copy()
        bad[0, 3, 1] = np.nan
        score_reference(scene, bad)
    with pytest.raises(ValueError, match="shape"):
        score_reference(scene, good[:, :5])
    with pytest.raises(ValueError, match="empty"):
        score_reference(scene, np.zeros((0, 8, 3)))
    with pytest.raises(ValueError, match="shape"):
        simulate_reference(scene, np.zeros((7, 3)), ScorerConfig())
    with pytest.raises(ValueError, match="previous_states"):
        score_reference(scene, good, previous_states=np.zeros((2, 41, 11)))


def test_ep_normalisation_pairwise_and_batch():
    scene = make_scene()
    plans = np.stack(
        [constant_speed_poses(speed=SPEED), constant_speed_poses(speed=12.0), constant_speed_poses(speed=5.0)]
    )
    pairwise = score_reference(scene, plans, ScorerConfig(ep_normalisation="pairwise"))
    np.testing.assert_allclose(pairwise.ep, [1.0, 1.0, pairwise.progress[2] / 40.0], atol=1e-6)
    batch = score_reference(scene, plans, ScorerConfig(ep_normalisation="batch"))
    np.testing.assert_allclose(batch.ep, batch.progress / batch.progress[1], atol=1e-9)
    assert batch.ep[0] < 1.0
    np.testing.assert_allclose(batch.ep_safe, batch.ep / batch.ep.max(), atol=1e-12)


def test_red_light_on_route_connector_fails_tlc():
    road_map = straight_road()
    polygons = [road_map.polygon(i) for i in range(road_map.num_polygons)] + [_rect(30.0, 40.0, -3.5, 0.0)]
    centerlines = [road_map.centerline(i) for i in range(road_map.num_polygons)]
    centerlines.append(np.array([[30.0, LANE_Y], [40.0, LANE_Y]]))
    vertices, offsets = pack_ragged(polygons)
    cl_vertices, cl_offsets = pack_ragged(centerlines)
    road_map = dataclasses.replace(
        road_map,
        polygon_ids=road_map.polygon_ids + ("connector",),
        polygon_layers=np.append(road_map.polygon_layers, np.int8(MapLayer.LANE_CONNECTOR)),
        polygon_on_route=np.append(road_map.polygon_on_route, True),
        polygon_vertices=vertices,
        polygon_offsets=offsets,
        centerline_vertices=cl_vertices,
        centerline_offsets=cl_offsets,
        speed_limits=np.append(road_map.speed_limits, 15.0),
    )
    red = np.zeros((NUM_OBJECT_STEPS, road_map.num_polygons), dtype=bool)
    red[:, -1] = True
    scene = dataclasses.replace(
        make_scene(),
        road_map=road_map,
        red_lights=red,
        red_lights_history=np.zeros((16, road_map.num_polygons), dtype=bool),
    )
    stop = np.stack([np.minimum(SPEED * np.arange(1, 9) * 0.5, 15.0), np.zeros(8), np.zeros(8)], axis=-1)
    result = score_reference(
        scene, np.stack([constant_speed_poses(), stop]), ScorerConfig(human_filter=False)
    )
    assert result.tlc[0] == 0.0 and result.nc[0] == 1.0  # red lights are not NC obstacles
    assert result.tlc[1] == 1.0


def test_human_filter_and_extended_comfort():
    scene = make_scene()
    swerve = constant_speed_poses()
    swerve[:, 1] = -np.linspace(0.5, 10.0, 8)
    swerve[:, 2] = -0.2
    human_future = scene.human_future.copy()
    human_future[4::5] = swerve  # the human leaves the road too
    scene = dataclasses.replace(scene, human_future=human_future)
    plans = np.stack([constant_speed_poses(), swerve])
    result = score_reference(scene, plans)
    assert result.dac[1] == 0.0 and result.pdm_score[1] == 0.0
    assert result.epdms[1] > 0.0  # DAC forgiven by the human filter
    unfiltered = score_reference(scene, plans, ScorerConfig(human_filter=False))
    assert unfiltered.epdms[1] == 0.0

    previous = result.states.copy()  # identical dynamics 0.5 s earlier (constant speed, straight)
    with_ec = score_reference(scene, plans[:1], previous_states=previous[:1])
    assert with_ec.ec[0] == 1.0
    assert with_ec.epdms[0] == pytest.approx(1.0)
