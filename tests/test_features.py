"""Model inputs and targets: no ground truth in the inputs, specs, seeded noise, exact rasters."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize
from matplotlib.path import Path as MplPath
from omegaconf import OmegaConf

from builders import GENERIC, PEDESTRIAN, VEHICLE, constant_velocity, make_scene, rect
from flowr2a.data.agent_input import AgentInput, agent_input
from flowr2a.data.features import FeatureConfig, build_features, feature_specs
from flowr2a.data.raster import BevGrid, polygon_mask
from flowr2a.data.sensor_input import InputConfig, build_inputs, input_channels
from flowr2a.data.targets import BevClass, TargetConfig, build_targets
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import DrivingCommand, ObjectType

REPO = Path(__file__).resolve().parents[1]
INPUTS = ("bev_input", "ego_status", "command")
EXACT = FeatureConfig(  # no sensor noise: rasters can be checked pixel by pixel
    inputs=InputConfig(
        detection_dropout=0.0, position_noise_std=0.0, heading_noise_std=0.0, road_dropout_patches=0
    )
)
# Default grid: row r has centre x = 47.5 - r, column c has centre y = 31.5 - c (ego frame, metres).
OCCUPANCY_T0, DRIVABLE, CENTERLINES, RED_LIGHTS, CROSSWALKS = 3, 4, 5, 6, 7


@pytest.fixture(scope="module")
def scenes():
    return generate_log(WorldConfig(), 0, "train", 0)


@pytest.fixture(scope="module")
def paper_cfg() -> FeatureConfig:
    with initialize(version_base=None, config_path="../conf"):
        cfg = compose("draw_features", overrides=["features=paper"])
    return FeatureConfig.from_dict(OmegaConf.to_container(cfg.features, resolve=True))


def _inputs(scene, cfg: FeatureConfig | None = None) -> dict[str, np.ndarray]:
    return build_inputs(agent_input(scene), (cfg or FeatureConfig()).inputs)


def _differs(a: dict, b: dict, name: str) -> bool:
    return a[name].shape != b[name].shape or a[name].tobytes() != b[name].tobytes()


# ================================================================================================ leaks
def _with_garbage_future(scene, seed: int = 1):
    """`scene` with every future and ground-truth field replaced by random values."""
    rng = np.random.default_rng(seed)
    states, valid = scene.object_states.copy(), scene.object_valid.copy()
    states[1:] = rng.normal(0.0, 50.0, states[1:].shape)
    valid[1:] = rng.random(valid[1:].shape) < 0.5
    road_map = dataclasses.replace(
        scene.road_map,
        polygon_on_route=rng.random(scene.road_map.num_polygons) < 0.5,
        route_centerline=rng.normal(0.0, 50.0, (17, 2)),
    )
    return dataclasses.replace(
        scene,
        object_states=states,
        object_valid=valid,
        red_lights=rng.random(scene.red_lights.shape) < 0.5,
        human_future=rng.normal(0.0, 10.0, (40, 3)),
        reference_trajectory=rng.normal(0.0, 10.0, (40, 3)),
        road_map=road_map,
        scene_type="garbage",
        seed=12345,
    )


def test_inputs_ignore_every_future_and_ground_truth_field(scenes):
    for scene in scenes[:2]:
        clean, dirty = _inputs(scene), _inputs(_with_garbage_future(scene))
        for name in INPUTS:
            assert clean[name].dtype == dirty[name].dtype
            assert not _differs(clean, dirty, name), f"{name} changed with the future / ground truth"


def test_inputs_do_change_with_the_past(scenes):
    """The positive control of the no-leak test: the inputs see the fields a planner may see."""
    scene = scenes[0]
    clean = _inputs(scene)
    history = scene.object_history.copy()
    history[..., 0] += 3.0  # every object 3 m further along global x in its whole history
    assert _differs(clean, _inputs(dataclasses.replace(scene, object_history=history)), "bev_input")
    ego_past, ego_history = scene.ego_past.copy(), scene.ego_history.copy()
    ego_past[0, 1] += 1.0
    ego_history[0, 1] += 1.0
    moved = _inputs(dataclasses.replace(scene, ego_past=ego_past, ego_history=ego_history))
    assert _differs(clean, moved, "ego_status")
    lights = scene.red_lights_history.copy()
    lights[-1] = ~lights[-1]
    assert _differs(clean, _inputs(dataclasses.replace(scene, red_lights_history=lights)), "bev_input")
    turned = _inputs(dataclasses.replace(scene, command=int(DrivingCommand.LEFT)))
    assert _differs(clean, turned, "command") and _differs(clean, turned, "ego_status")


def test_agent_input_holds_no_future_or_route_field(scenes):
    names = {f.name for f in dataclasses.fields(AgentInput)}
    names |= {f.name for f in dataclasses.fields(type(agent_input(scenes[0]).static_map))}
    forbidden = {"object_states", "object_valid", "red_lights", "human_future", "reference_trajectory"}
    assert not names & (forbidden | {"polygon_on_route", "route_centerline", "road_map"})
    observed = agent_input(scenes[0])
    assert not observed.object_history.flags.writeable
    assert not np.shares_memory(observed.object_history, scenes[0].object_history)


# =============================================================================================== specs
def test_features_match_their_specs(scenes, paper_cfg):
    for cfg in (FeatureConfig(), paper_cfg):
        specs = feature_specs(cfg)
        for scene in scenes[:2]:
            features = build_features(scene, cfg)
            assert set(features) == set(specs)
            for name, (shape, dtype) in specs.items():
                assert features[name].shape == shape and features[name].dtype == dtype, name
    assert feature_specs(FeatureConfig())["bev_input"][0] == (8, 64, 64)
    assert feature_specs(paper_cfg)["bev_input"][0] == (8, 256, 256)
    assert feature_specs(paper_cfg)["bev_semantic"][0] == (128, 256)


def test_conf_files_match_the_dataclass_defaults(paper_cfg):
    data = yaml.safe_load((REPO / "conf/features/default.yaml").read_text())
    assert FeatureConfig.from_dict(data) == FeatureConfig()
    assert paper_cfg.inputs.grid == BevGrid((-32.0, 32.0), (-32.0, 32.0), 0.25)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"inputs": {"grid": {"resolution": 0.7}}}, r"features\.inputs\.grid\.x_range"),
        ({"targets": {"grid": {"resolution": -1.0}}}, r"features\.targets\.grid\.resolution=-1\.0"),
        ({"inputs": {"detection_dropout": 1.5}}, r"features\.inputs\.detection_dropout=1\.5"),
        ({"inputs": {"road_dropout_probability": -0.1}}, r"road_dropout_probability=-0\.1"),
        ({"inputs": {"history_frames": [0, 16]}}, r"history_frames=\[0, 16\]"),
        ({"inputs": {"position_noise_std": -1.0}}, r"position_noise_std=-1\.0"),
        ({"targets": {"max_agents": 0}}, r"features\.targets\.max_agents=0"),
        ({"inputs": {"grid": {"x_range": [5.0, -5.0]}}}, "empty range"),
        ({"input": {}}, "unknown keys"),
    ],
)
def test_bad_feature_configs_are_rejected(data, message):
    with pytest.raises(ValueError, match=message):
        FeatureConfig.from_dict(data)


# =============================================================================================== noise
def test_noise_is_a_function_of_token_and_seed(scenes):
    scene = scenes[0]
    first, again = _inputs(scene), _inputs(scene)
    assert not _differs(first, again, "bev_input")
    other_token = _inputs(dataclasses.replace(scene, token="another"))
    other_seed = _inputs(scene, FeatureConfig(inputs=InputConfig(seed=1)))
    assert _differs(first, other_token, "bev_input") and _differs(first, other_seed, "bev_input")
    # Only the noise depends on the token: without noise, the token changes nothing.
    exact = _inputs(scene, EXACT)
    assert not _differs(exact, _inputs(dataclasses.replace(scene, token="another"), EXACT), "bev_input")
    assert _differs(exact, first, "bev_input")


# ============================================================================================ rasters
def _hand_scene():
    """Straight road (builders): ego at global (0, -5.25) heading +x, so ego frame = global + (0, 5.25)."""
    objects = [
        # ego frame (20.5, 3.5), 4.4 x 2.4: x in [18.3, 22.7] -> rows 25..29; y in [2.3, 4.7] -> cols 27..29
        {"type": VEHICLE, "states": constant_velocity(20.5, -1.75), "length": 4.4, "width": 2.4},
        # ego frame (10.2, -6.3), 0.7 x 0.7: the one pixel centre (10.5, -6.5) = pixel (37, 38)
        {"type": PEDESTRIAN, "states": constant_velocity(10.2, -11.55), "length": 0.7, "width": 0.7},
        # ego frame (-8.5, 5.5), 2.4 x 2.4 generic object: rows 55..57, cols 25..27
        {"type": GENERIC, "states": constant_velocity(-8.5, 0.25), "length": 2.4, "width": 2.4},
    ]
    extra = [
        ("connector", MapLayer.LANE_CONNECTOR, rect(30, 40, -7, -3.5), False),
        ("crosswalk", MapLayer.CROSSWALK, rect(40, 43, -7, 3.5), False),
    ]
    scene = make_scene(objects, extra=extra)
    road_map = scene.road_map
    lines = [np.zeros((0, 2))] * road_map.num_polygons
    lines[road_map.index_of("lane_right")] = np.array([[-60.0, -5.0], [200.0, -5.0]])  # ego y 0.25 -> col 31
    offsets = np.concatenate([[0], np.cumsum([len(line) for line in lines])]).astype(np.int64)
    road_map = dataclasses.replace(
        road_map, centerline_vertices=np.concatenate(lines), centerline_offsets=offsets
    )
    lights = scene.red_lights_history.copy()
    lights[-1, road_map.index_of("connector")] = True
    return dataclasses.replace(scene, road_map=road_map, red_lights_history=lights)


def _block(rows: range, cols: range, shape=(64, 64)) -> np.ndarray:
    mask = np.zeros(shape, dtype=bool)
    mask[rows.start : rows.stop, cols.start : cols.stop] = True
    return mask


def test_rasters_put_known_geometry_at_the_documented_pixels():
    scene = _hand_scene()
    features = build_features(scene, EXACT)
    bev, semantic = features["bev_input"].astype(bool), features["bev_semantic"]
    assert EXACT.inputs.grid.ego_pixel == (48.0, 32.0)  # the rear axle: top-left corner of pixel (48, 32)
    assert input_channels(EXACT.inputs)[OCCUPANCY_T0] == "objects_t0"

    vehicle, pedestrian, generic = (
        _block(range(25, 30), range(27, 30)),
        _block(range(37, 38), range(38, 39)),
        _block(range(55, 58), range(25, 28)),
    )
    for frame in range(4):  # the builders' objects stand still over the history
        np.testing.assert_array_equal(bev[frame], vehicle | pedestrian | generic)
    road = _block(range(64), range(23, 34))  # roadblocks y in [-7, 3.5] global -> ego [-1.75, 8.75]
    np.testing.assert_array_equal(bev[DRIVABLE], road)
    np.testing.assert_array_equal(bev[CENTERLINES], _block(range(64), range(31, 32)))
    np.testing.assert_array_equal(bev[RED_LIGHTS], _block(range(8, 18), range(30, 34)))  # x in [30, 40]
    crosswalk = _block(range(5, 8), range(23, 34))  # x in [40, 43]
    np.testing.assert_array_equal(bev[CROSSWALKS], crosswalk)

    expected = np.zeros((64, 64), dtype=np.uint8)
    for label, mask in [
        (BevClass.ROAD, road),
        (BevClass.WALKWAY, crosswalk),
        (BevClass.CENTERLINE, _block(range(64), range(31, 32))),
        (BevClass.STATIC_OBJECT, generic),
        (BevClass.VEHICLE, vehicle),
        (BevClass.PEDESTRIAN, pedestrian),
    ]:
        expected[mask] = label
    np.testing.assert_array_equal(semantic, expected)


def test_box_heading_turns_the_right_way_on_the_image():
    """A box heading 45 deg to the LEFT of forward runs up and to the LEFT of the image."""
    box = {
        "type": VEHICLE,
        "states": constant_velocity(20.0, -5.25, heading=np.pi / 4),
        "length": 10.0,
        "width": 0.8,
    }
    occupancy = build_features(make_scene([box]), EXACT)["bev_input"][OCCUPANCY_T0]  # centre at ego (20, 0)
    ahead_left = (int(48 - (20 + 3.5)), int(32 - 3.5))  # 3.5 m along x and y: on the box axis
    ahead_right = (int(48 - (20 + 3.5)), int(32 + 3.5))
    assert occupancy[ahead_left] == 1 and occupancy[ahead_right] == 0


def test_polygon_fill_equals_matplotlib_contains_points():
    grid = BevGrid()
    rows, cols = np.mgrid[0:64, 0:64]
    x, y = grid.pixel_centres(rows, cols)
    centres = np.stack([x.ravel(), y.ravel()], axis=1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, 12))
        ring = rng.uniform(-20, 40, 2) + rng.uniform(3, 40, (12, 1)) * np.stack(
            [np.cos(angles), np.sin(angles)], 1
        )
        expected = MplPath(ring).contains_points(centres).reshape(64, 64)
        np.testing.assert_array_equal(polygon_mask(grid, [ring]), expected)


# ========================================================================================== ego status
def test_ego_status_is_the_history_in_the_t0_frame():
    """Ego at t0 at global (100, 50) heading north; each frame's expected row worked out by hand."""
    scene = make_scene()
    past = np.zeros((16, 7))
    past[:] = (100.0, 50.0, np.pi / 2, 7.0, 0.1, 0.5, 0.2)  # t0 and the frames in between
    past[0] = (100.0, 40.0, np.pi / 2, 5.0, 0.0, 1.0, 0.0)  # 10 m behind
    past[5] = (101.0, 45.0, np.pi / 2 + 0.1, 6.0, 0.0, 0.0, 0.0)  # 5 m behind, 1 m to the right
    past[10] = (100.0, 47.0, np.pi / 2 - 0.2 + 2 * np.pi, 6.5, 0.0, -0.3, 0.0)  # heading wraps to -0.2
    scene = dataclasses.replace(
        scene,
        ego_past=past,
        ego_history=past[[0, 5, 10, 15]],
        ego_state=past[-1],
        command=int(DrivingCommand.RIGHT),
    )
    right = [0.0, 0.0, 1.0, 0.0]
    expected = np.array(
        [
            [-10.0, 0.0, 0.0, 5.0, 0.0, 1.0, 0.0, *right],
            [-5.0, -1.0, 0.1, 6.0, 0.0, 0.0, 0.0, *right],
            [-3.0, 0.0, -0.2, 6.5, 0.0, -0.3, 0.0, *right],
            [0.0, 0.0, 0.0, 7.0, 0.1, 0.5, 0.2, *right],
        ]
    )
    inputs = _inputs(scene)
    np.testing.assert_allclose(inputs["ego_status"], expected.reshape(-1), atol=1e-5)
    assert inputs["command"] == DrivingCommand.RIGHT


# ====================================================================================== agent targets
def test_agent_boxes_are_the_nearest_vehicles_in_range():
    def at(x, y, kind=VEHICLE):  # ego-frame position -> builders object
        return {"type": kind, "states": constant_velocity(x, y - 5.25)}

    objects = [
        at(30.0, 0.0),
        at(10.0, 3.0),
        at(-10.0, 0.0),
        at(60.0, 0.0),  # beyond agent_x_range
        at(5.0, 40.0),  # beyond agent_y_range
        at(3.0, 0.0, PEDESTRIAN),  # not a vehicle
        at(20.0, -3.0, ObjectType.BICYCLE),
    ]
    scene = make_scene(objects)
    targets = build_targets(scene, TargetConfig(max_agents=5))
    np.testing.assert_allclose(
        targets["agent_boxes"][:4, :2], [[-10, 0], [10, 3], [20, -3], [30, 0]], atol=1e-9
    )
    np.testing.assert_allclose(targets["agent_boxes"][:4, 3:], [[4.5, 2.0]] * 4)
    np.testing.assert_array_equal(targets["agent_valid"], [True] * 4 + [False])
    assert not targets["agent_boxes"][4].any()
    few = build_targets(scene, TargetConfig(max_agents=2, bicycles_as_vehicles=False))
    np.testing.assert_allclose(few["agent_boxes"][:, :2], [[-10, 0], [10, 3]], atol=1e-9)
    np.testing.assert_allclose(
        build_targets(scene, TargetConfig())["human_poses"], scene.human_poses, atol=1e-6
    )


def test_agent_boxes_of_generated_scenes_are_sorted_in_range_and_padded(scenes):
    cfg = TargetConfig()
    for scene in scenes:
        targets = build_targets(scene, cfg)
        boxes, valid = targets["agent_boxes"], targets["agent_valid"]
        n = int(valid.sum())
        assert valid[:n].all() and not valid[n:].any() and not boxes[n:].any()
        distance = np.hypot(boxes[:n, 0], boxes[:n, 1])
        assert np.all(np.diff(distance) >= 0)
        assert np.all((boxes[:n, 0] >= -16) & (boxes[:n, 0] <= 48) & (np.abs(boxes[:n, 1]) <= 32))
        vehicles = np.isin(scene.object_types, cfg.vehicle_types) & scene.object_valid[0]
        xy = scene.to_ego_frame(scene.object_states[0, vehicles, :2])
        in_range = (xy[:, 0] >= -16) & (xy[:, 0] <= 48) & (np.abs(xy[:, 1]) <= 32)
        assert n == min(cfg.max_agents, int(in_range.sum()))


# =============================================================================================== picture
def test_draw_features_app_writes_a_png(tmp_path):
    spec = importlib.util.spec_from_file_location("draw_features_app", REPO / "draw_features.py")
    app = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(app)
    out = tmp_path / "features.png"
    with initialize(version_base=None, config_path="../conf"):
        cfg = compose("draw_features", overrides=[f"out={out}"])
    app.make_picture(cfg)
    assert out.stat().st_size > 20_000
    with initialize(version_base=None, config_path="../conf"), pytest.raises(ValueError, match="frame=9"):
        app.validate_config(compose("draw_features", overrides=["frame=9"]))
