"""The procedural world: deterministic, well-formed scenes; strict configs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from flowr2a.sim.geometry import rectangles_intersect
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import DrivingCommand, Scene

CFG = WorldConfig()


@pytest.fixture(scope="module")
def logs():
    return [generate_log(CFG, 3, "train", i) for i in range(8)]


def test_same_seed_same_scenes_and_different_seeds_differ():
    a = generate_log(CFG, 11, "train", 2)
    b = generate_log(CFG, 11, "train", 2)
    for x, y in zip(a, b):
        assert x.token == y.token
        np.testing.assert_array_equal(x.object_states, y.object_states)
        np.testing.assert_array_equal(x.road_map.polygon_vertices, y.road_map.polygon_vertices)
        np.testing.assert_array_equal(x.reference_trajectory, y.reference_trajectory)
    c = generate_log(CFG, 12, "train", 2)
    assert c[0].token != a[0].token
    assert not np.array_equal(c[0].ego_state, a[0].ego_state)


def test_frames_are_consecutive_half_seconds_of_one_log(logs):
    for frames in logs:
        assert [s.frame_index for s in frames] == list(range(CFG.log.frames_per_log))
        assert frames[0].previous_token is None
        for before, after in zip(frames, frames[1:]):
            assert after.previous_token == before.token and after.log_token == before.log_token
            # the ego state 0.5 s later is the logged human pose at 0.5 s
            np.testing.assert_allclose(
                before.poses_to_global(before.human_future[4])[:2], after.ego_state[:2], atol=1e-6
            )


def test_scene_contents_are_well_formed(logs):
    types = set()
    for frames in logs:
        for scene in frames:
            types.add(scene.scene_type)
            rm = scene.road_map
            for i in range(rm.num_polygons):
                assert shapely.Polygon(rm.polygon(i)).is_valid, rm.polygon_ids[i]
            assert rm.polygon_on_route.any() and len(rm.route_centerline) >= 2
            assert scene.command in set(DrivingCommand)
            np.testing.assert_allclose(scene.ego_history[-1], scene.ego_state)
            assert np.isfinite(scene.human_future).all() and np.isfinite(scene.object_states).all()
            assert np.abs(scene.human_future[0, :2]).max() < 3.0  # 0.1 s from the ego
            k = len(scene.object_track_ids)
            assert len(set(scene.object_track_ids)) == k
            # lights are only ever red on lane connectors
            red_layers = rm.polygon_layers[scene.red_lights.any(0)]
            assert (red_layers == MapLayer.LANE_CONNECTOR).all()
    assert len(types) >= 3


def test_no_object_overlaps_the_ego_at_t0(logs):
    for frames in logs:
        for s in frames:
            k = len(s.object_track_ids)
            h = s.ego_state[2]
            centre = s.ego_state[:2] + 1.461 * np.array([np.cos(h), np.sin(h)])
            overlap = rectangles_intersect(
                np.repeat(centre[None], k, 0),
                np.full(k, h),
                np.repeat([[2.588, 1.1485]], k, 0),
                s.object_states[0, :, :2],
                s.object_states[0, :, 2],
                0.5 * s.object_sizes[:, :2],
            )
            assert not overlap.any(), [s.object_track_ids[i] for i in np.flatnonzero(overlap)]


def test_save_and_load_round_trip(tmp_path, logs):
    scene = logs[0][1]
    scene.save(tmp_path / "scene.npz")
    back = Scene.load(tmp_path / "scene.npz")
    assert back.token == scene.token and back.previous_token == scene.previous_token
    assert back.road_map.polygon_ids == scene.road_map.polygon_ids
    np.testing.assert_array_equal(back.object_states, scene.object_states)
    np.testing.assert_array_equal(back.red_lights, scene.red_lights)


def test_bad_world_configs_are_rejected():
    with pytest.raises(ValueError, match="unknown keys \\['lanes'\\] in world.map"):
        WorldConfig.from_dict({"map": {"lanes": 3}})
    with pytest.raises(ValueError, match="empty range"):
        WorldConfig.from_dict({"traffic": {"pedestrians": [5, 2]}})
    with pytest.raises(ValueError, match="unknown keys"):
        WorldConfig.from_dict({"wrld": {}})
    with pytest.raises(ValueError, match="scene_type_weights"):
        generate_log(WorldConfig.from_dict({"map": {"scene_type_weights": {"straight": 0.0}}}), 0, "train", 0)


def test_conf_files_match_the_dataclass_defaults():
    import yaml

    from flowr2a.sim.config import ScorerConfig

    root = Path(__file__).resolve().parents[1] / "conf"
    assert WorldConfig.from_dict(yaml.safe_load((root / "world/default.yaml").read_text())) == WorldConfig()
    assert ScorerConfig.from_dict(yaml.safe_load((root / "sim/navsim.yaml").read_text())) == ScorerConfig()
