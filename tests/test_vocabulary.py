"""The trajectory vocabulary: determinism, shapes, the GTRS view, persistence errors, config checks,
coverage, k-means on toy data and the kinematics of the perturbed trajectories."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize

from flowr2a.data.coverage import coverage
from flowr2a.data.kmeans import kmeans
from flowr2a.data.vocabulary import (
    VocabConfig,
    build_vocabulary,
    gtrs_view,
    human_futures,
    perturb,
    source_world,
)
from flowr2a.data.vocabulary_file import load_vocabulary, save_vocabulary, sidecar_path
from flowr2a.world.config import WorldConfig

REPO = Path(__file__).resolve().parents[1]
WORLD = WorldConfig()
# The smallest vocabulary a user may build, from one source log: about a second per build.
TINY = VocabConfig(
    size=256,
    source_logs=1,
    perturbations_per_trajectory=24,
    primitive_speeds=2,
    primitives_per_speed=32,
    kmeans_iterations=5,
    holdout_logs=1,
)


@pytest.fixture(scope="module")
def tiny_vocab() -> np.ndarray:
    return build_vocabulary(WORLD, TINY)


@pytest.fixture(scope="module")
def humans() -> tuple[np.ndarray, np.ndarray]:
    return human_futures(source_world(WORLD, TINY), 0, TINY.source_split, 2)  # 32 trajectories


def straight(speed: float) -> np.ndarray:
    """(40, 3) constant speed along x."""
    t = 0.1 * np.arange(1, 41)
    return np.stack([speed * t, np.zeros(40), np.zeros(40)], axis=-1)


# ========================================================================================== build
def test_build_is_deterministic_for_a_seed_and_seeds_differ(tiny_vocab):
    again = build_vocabulary(WORLD, TINY)
    assert again.tobytes() == tiny_vocab.tobytes()
    other = build_vocabulary(WORLD, dataclasses.replace(TINY, seed=1))
    assert not np.array_equal(other, tiny_vocab)


def test_shapes_dtype_and_values(tiny_vocab):
    assert tiny_vocab.shape == (256, 40, 3) and tiny_vocab.dtype == np.float32
    assert np.isfinite(tiny_vocab).all()
    assert np.abs(tiny_vocab[..., 2]).max() <= np.pi
    assert len(np.unique(tiny_vocab.reshape(256, -1), axis=0)) == 256  # no empty (duplicated) cluster
    assert (tiny_vocab[:, -1, 0] > -0.1).all()  # forward only


def test_gtrs_view_takes_poses_4_9_to_39():
    vocab = np.arange(5 * 40 * 3, dtype=np.float32).reshape(5, 40, 3)
    view = gtrs_view(vocab)
    assert view.shape == (5, 8, 3)
    np.testing.assert_array_equal(view, vocab[:, [4, 9, 14, 19, 24, 29, 34, 39]])
    with pytest.raises(ValueError, match=r"\(V, 40, 3\)"):
        gtrs_view(vocab[:, :8])


# ===================================================================================== persistence
def test_save_load_round_trip_and_sidecar(tmp_path, tiny_vocab):
    path = tmp_path / "vocabulary.npy"
    save_vocabulary(path, tiny_vocab, "abc123", config={"size": 256})
    np.testing.assert_array_equal(load_vocabulary(path, expected_size=256), tiny_vocab)
    meta = yaml.safe_load(sidecar_path(path).read_text())
    assert meta["size"] == 256 and meta["config_fingerprint"] == "abc123" and len(meta["sha256"]) == 64
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vocabulary.json", "vocabulary.npy"]  # no temp left


def test_load_errors_name_the_file(tmp_path, tiny_vocab):
    path = tmp_path / "vocabulary.npy"
    with pytest.raises(FileNotFoundError, match="vocabulary.npy"):
        load_vocabulary(path)
    save_vocabulary(path, tiny_vocab, "fp")
    with pytest.raises(ValueError, match=r"vocabulary.npy has 256 entries; expected 1024"):
        load_vocabulary(path, expected_size=1024)

    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(ValueError, match="vocabulary.npy is unreadable"):
        load_vocabulary(path)

    path.write_bytes(data[:-4] + b"\x00\x00\x80\x7f")  # one float changed, the file still parses
    with pytest.raises(ValueError, match="vocabulary.npy does not match the sha256"):
        load_vocabulary(path)

    np.save(path, tiny_vocab.astype(np.float64))
    with pytest.raises(ValueError, match="vocabulary.npy holds float64"):
        load_vocabulary(path)

    sidecar_path(path).unlink()
    with pytest.raises(FileNotFoundError, match="vocabulary.json"):
        load_vocabulary(path)


def test_a_sidecar_without_its_npy_is_no_vocabulary(tmp_path, tiny_vocab, monkeypatch):
    """The sidecar is written first and the .npy last, so a save killed between the two leaves a sidecar
    alone: no vocabulary (load names the missing .npy, a builder checking for the .npy rebuilds)."""
    path = tmp_path / "vocabulary.npy"

    def killed(f, *args, **kwargs):  # the process dies half-way through writing the array
        f.write(b"\x93NUMPY half")
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(np, "save", killed)
        with pytest.raises(KeyboardInterrupt):
            save_vocabulary(path, tiny_vocab, "fp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vocabulary.json"]  # no .npy, no temp file
    assert yaml.safe_load(sidecar_path(path).read_text())["config_fingerprint"] == "fp"
    with pytest.raises(FileNotFoundError, match=r"vocabulary\.npy does not exist"):
        load_vocabulary(path)

    save_vocabulary(path, tiny_vocab, "fp")  # the next run rebuilds over the orphaned sidecar
    np.testing.assert_array_equal(load_vocabulary(path, expected_size=256), tiny_vocab)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vocabulary.json", "vocabulary.npy"]


# ========================================================================================== config
def test_config_validation_names_the_value_and_the_range():
    with pytest.raises(ValueError, match=r"vocab.size=100 must be an integer in 256 .. 8192"):
        VocabConfig(size=100)
    with pytest.raises(ValueError, match=r"vocab.size=16384"):
        VocabConfig(size=16384)
    with pytest.raises(ValueError, match=r"vocab.source_split='train' is a dataset split"):
        VocabConfig(source_split="train")
    with pytest.raises(ValueError, match=r"holdout_split='vocab' must differ"):
        VocabConfig(holdout_split="vocab")
    with pytest.raises(ValueError, match=r"vocab.lateral_probability=1.5 must be in \[0, 1\]"):
        VocabConfig(lateral_probability=1.5)
    with pytest.raises(ValueError, match="unknown keys"):
        VocabConfig.from_dict({"sise": 1024})
    with pytest.raises(ValueError, match="empty range"):
        VocabConfig.from_dict({"accel": [3.0, -6.0]})


def test_conf_files_match_the_dataclass_defaults():
    default = yaml.safe_load((REPO / "conf/vocab/default.yaml").read_text())
    assert VocabConfig.from_dict(default) == VocabConfig()
    assert set(default) == {f.name for f in dataclasses.fields(VocabConfig)}
    with initialize(version_base=None, config_path="../conf"):
        paper = compose("build_vocab", overrides=["vocab=paper"])
    assert VocabConfig.from_dict(dict(paper.vocab)).size == 8192


# ========================================================================================= coverage
def test_coverage_on_a_toy_case_with_a_known_answer():
    vocab = np.stack([straight(5.0), straight(10.0)]).astype(np.float32)  # (2, 40, 3)
    shifted = straight(10.0)
    shifted[:, 1] += 1.5  # 1.5 m beside entry 1 at every pose
    result = coverage(vocab, np.stack([straight(5.0), shifted]))
    for name in ("min_ade_8", "min_ade_40", "min_fde"):
        row = result[name]
        assert row["mean"] == pytest.approx(0.75) and row["median"] == pytest.approx(0.75)
        assert row["p90"] == pytest.approx(1.35)
        assert row["within_1m"] == 0.5 and row["within_2m"] == 1.0
    assert result["num_held_out"] == 2 and result["vocab_size"] == 2


# ========================================================================================== k-means
def test_kmeans_finds_separated_blobs_and_leaves_no_cluster_empty():
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    data = (centres[:, None] + 0.1 * rng.normal(size=(3, 50, 2))).reshape(-1, 2).astype(np.float32)
    labels = kmeans(data, 3, 10, np.random.default_rng(1))
    assert all(len(np.unique(labels[i * 50 : (i + 1) * 50])) == 1 for i in range(3))
    assert len(np.unique(labels)) == 3
    # Duplicates: 20 identical points and 3 distinct ones, 5 clusters -> every cluster keeps a member.
    dup = np.concatenate([np.zeros((20, 2)), [[1.0, 0.0], [0.0, 1.0], [5.0, 5.0]]]).astype(np.float32)
    labels = kmeans(dup, 5, 10, np.random.default_rng(0))
    assert np.bincount(labels, minlength=5).min() >= 1
    with pytest.raises(ValueError, match="k=30 clusters need"):
        kmeans(dup, 30, 10, np.random.default_rng(0))


# ===================================================================================== perturbations
def _motion_heading_error(trajectories: np.ndarray, min_step: float = 0.05) -> np.ndarray:
    """|direction of each 0.1 s step - the mean heading over the step| where the step moves > min_step."""
    poses = np.concatenate([np.zeros((len(trajectories), 1, 3)), trajectories], axis=1)  # (N, 41, 3)
    step = np.diff(poses[..., :2], axis=1)  # (N, 40, 2)
    direction = np.arctan2(step[..., 1], step[..., 0])
    turn = np.angle(np.exp(1j * np.diff(poses[..., 2], axis=1)))
    mid = poses[:, :-1, 2] + 0.5 * turn
    error = np.abs(np.angle(np.exp(1j * (direction - mid))))
    return error[np.linalg.norm(step, axis=-1) > min_step]


def test_perturbed_trajectories_drive_forward_along_their_heading(humans):
    futures, speeds = humans
    copies = perturb(futures, speeds, TINY, np.random.default_rng(0))  # (M * 24, 40, 3)
    assert copies.shape == (len(futures) * 24, 40, 3) and np.isfinite(copies).all()
    assert _motion_heading_error(copies).max() < 0.1
    poses = np.concatenate([np.zeros((len(copies), 1, 3)), copies], axis=1)
    step = np.diff(poses[..., :2], axis=1)
    forward = step[..., 0] * np.cos(poses[:, :-1, 2]) + step[..., 1] * np.sin(poses[:, :-1, 2])
    assert forward.min() > -1e-6  # never reversing
    assert np.linalg.norm(step, axis=-1).max() < 0.1 * 25.0  # no jump beyond 25 m/s


def test_perturbations_with_known_outcomes():
    human, speed = straight(10.0)[None], np.array([10.0])
    fixed = dict(
        perturbations_per_trajectory=1,
        accel_probability=0.0,
        yaw_rate_probability=0.0,
        lateral_probability=0.0,
    )
    rng = np.random.default_rng(0)

    half = perturb(human, speed, dataclasses.replace(TINY, **fixed, speed_scale=(0.5, 0.5)), rng)[0]
    np.testing.assert_allclose(half[:, 0], 0.5 * human[0, :, 0], atol=1e-9)
    faster = perturb(human, speed, dataclasses.replace(TINY, **fixed, speed_scale=(3.0, 3.0)), rng)[0]
    assert faster[-1, 0] == pytest.approx(4.0 * TINY.max_speed)  # scaled up to max_speed, not 30 m/s

    stop = dict(fixed, accel_probability=1.0, accel=(-5.0, -5.0))
    braked = perturb(human, speed, dataclasses.replace(TINY, **stop), rng)[0]
    assert braked[-1, 0] == pytest.approx(10.0**2 / (2 * 5.0), abs=1e-6)  # stops after v^2 / 2a
    assert np.abs(braked[..., 1:]).max() < 1e-9

    # A full lane change (12 m ramp, done by 12 m of the 40 m) ends 3.5 m to the side, parallel again.
    change = dict(
        fixed,
        speed_scale=(1.0, 1.0),
        lateral_probability=1.0,
        lateral_offset=(3.5, 3.5),
        lateral_duration=(1.0, 1.0),
        lateral_start=(0.0, 0.0),
    )
    shifted = perturb(human, speed, dataclasses.replace(TINY, **change), rng)[0]
    assert abs(shifted[-1, 1]) == pytest.approx(3.5, abs=1e-6) and shifted[-1, 2] == pytest.approx(
        0.0, abs=1e-6
    )
    assert np.abs(shifted[:, 2]).max() == pytest.approx(np.arctan(np.pi / 2 * 3.5 / 12.0), abs=0.02)

    # A yaw-rate change of 0.1 rad/s at constant speed turns the heading by 0.4 rad over 4 s.
    bend = dict(fixed, speed_scale=(1.0, 1.0), yaw_rate_probability=1.0, yaw_rate=(0.1, 0.1))
    bent = perturb(human, speed, dataclasses.replace(TINY, **bend), rng)[0]
    assert bent[-1, 2] == pytest.approx(0.4, abs=1e-6) and bent[-1, 1] > 0  # turning left
    assert np.hypot(*np.diff(bent[:, :2], axis=0).T).sum() == pytest.approx(39.0, rel=1e-3)  # same speed


# ============================================================================================ script
def test_build_vocab_app_writes_its_outputs_and_refuses_to_overwrite(tmp_path):
    spec = importlib.util.spec_from_file_location("build_vocab_app", REPO / "build_vocab.py")
    app = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(app)
    tiny = [f"vocab.{k}={v}" for k, v in dataclasses.asdict(TINY).items() if not isinstance(v, tuple)]
    with initialize(version_base=None, config_path="../conf"):
        cfg = compose("build_vocab", overrides=[*tiny, f"out_dir={tmp_path}"])
    report = app.run(cfg, "test")
    assert {p.name for p in tmp_path.iterdir()} >= set(app.RESULT_FILES)
    assert load_vocabulary(tmp_path / "vocabulary.npy", expected_size=256).shape == (256, 40, 3)
    assert 0.0 <= report["coverage"]["min_ade_8"]["within_2m"] <= 1.0
    with pytest.raises(FileExistsError, match="overwrite=true"):
        app.validate(cfg)
