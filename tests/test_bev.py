"""BEV picture, the draw_scene Hydra app's config checks and the generic motion-primitive set."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize
from omegaconf import OmegaConf

from flowr2a.sim.motion_primitives import motion_primitives
from flowr2a.viz import draw_scene
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log

REPO = Path(__file__).resolve().parents[1]


def _load_app():
    spec = importlib.util.spec_from_file_location("draw_scene_app", REPO / "draw_scene.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def scene():
    return generate_log(WorldConfig(), 0, "train", 0)[0]


def test_draw_scene_writes_png(scene, tmp_path):
    trajectories = motion_primitives(float(scene.ego_state[3]), 5, seed=0)
    values = np.array([0.0, 0.25, 0.5, 1.0, np.nan])
    ax = draw_scene(scene, trajectories=trajectories, values=values, metric_name="epdms", extent=40.0)
    out = tmp_path / "scene.png"
    ax.figure.savefig(out)
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert ax.get_xlim() == (-40.0, 40.0) and ax.get_ylim() == (-40.0, 40.0)
    labels = [a.get_ylabel() for a in ax.figure.axes]
    assert "epdms" in labels  # the colorbar


def test_draw_scene_without_trajectories_and_global_frame(scene, tmp_path):
    ax = draw_scene(scene, ego_frame=False, extent=30.0, title="global")
    ax.figure.savefig(tmp_path / "global.png")
    assert (tmp_path / "global.png").stat().st_size > 0
    assert len(ax.figure.axes) == 1  # no colorbar without values


def test_draw_scene_rejects_mismatched_values(scene):
    trajectories = motion_primitives(5.0, 4, seed=0)
    with pytest.raises(ValueError, match="one entry per trajectory"):
        draw_scene(scene, trajectories=trajectories, values=np.zeros(3))


def test_unknown_metric_is_a_clear_error():
    app = _load_app()
    with initialize(version_base=None, config_path="../conf"):
        cfg = compose(config_name="draw_scene", overrides=["metric=not_a_metric"])
    with pytest.raises(ValueError, match="unknown metric 'not_a_metric'.*epdms"):
        app.validate_config(cfg)
    with pytest.raises(ValueError, match="unknown metric"):
        app.make_picture(cfg)  # fails before any scene is generated


def test_world_config_yaml_matches_dataclass_defaults():
    app = _load_app()
    with initialize(version_base=None, config_path="../conf"):
        cfg = compose(config_name="draw_scene")
    assert app.validate_config(cfg) == WorldConfig()
    world = OmegaConf.to_container(cfg.world)
    for section in dataclasses.fields(WorldConfig):
        assert set(world[section.name]) == {
            f.name for f in dataclasses.fields(getattr(WorldConfig(), section.name))
        }


def test_motion_primitives_shape_determinism_and_start():
    for speed in (0.0, 3.0, 12.5):
        a = motion_primitives(speed, 60, seed=3)
        b = motion_primitives(speed, 60, seed=3)
        assert a.shape == (60, 40, 3)
        assert np.all(np.isfinite(a))
        np.testing.assert_array_equal(a, b)
        # the first pose (t0 + 0.1 s) is within the distance the ego can cover in 0.1 s
        assert np.all(np.hypot(a[:, 0, 0], a[:, 0, 1]) <= 0.1 * (speed + 2.5 * 0.1) + 1e-9)
        assert np.all(np.abs(a[:, 0, 2]) < 0.05)
        # never reverses: x of consecutive poses along each path's own heading does not go backwards
        step = np.diff(a[:, :, :2], axis=1)
        along = step[..., 0] * np.cos(a[:, :-1, 2]) + step[..., 1] * np.sin(a[:, :-1, 2])
        assert np.all(along > -1e-6)
    assert not np.array_equal(motion_primitives(10.0, 60, seed=0), motion_primitives(10.0, 60, seed=1))
    assert motion_primitives(10.0, 1, seed=0).shape == (1, 40, 3)
    straight = motion_primitives(10.0, 60, seed=0)
    # "keep speed, go straight" is in the grid
    assert np.any(np.all(np.abs(straight[:, :, 1]) < 1e-9, axis=1) & np.isclose(straight[:, -1, 0], 40.0))
    with pytest.raises(ValueError):
        motion_primitives(float("nan"), 5, seed=0)
    with pytest.raises(ValueError):
        motion_primitives(5.0, 0, seed=0)
