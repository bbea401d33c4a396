"""The labeling pipeline and the store: round trip against direct scoring, sharding, resume after a real
kill (byte-for-byte equal to an uninterrupted run), fingerprints, and corruption detection."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_DATA, run_script

from flowr2a.data.config import DataConfig, PairDrawsConfig, ShardSpec, SplitConfig
from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.data.features import FeatureConfig, build_features
from flowr2a.data.label_schema import decode
from flowr2a.data.labeling import LabelJob
from flowr2a.data.pipeline import ensure_labeled, label_shard, open_store_split
from flowr2a.data.store_files import StoreError
from flowr2a.data.store_keys import store_fingerprint, store_location
from flowr2a.data.vocabulary import VocabConfig
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference_planner import planned_log
from flowr2a.sim.scorer import score
from flowr2a.world.config import WorldConfig

ROOT = Path(__file__).resolve().parents[1]
TINY_VOCAB = {"size": 256, "source_logs": 2, "holdout_logs": 1}  # conftest.TINY_DATA's vocabulary
TINY_VOCAB_OVERRIDES = [f"vocab.{k}={v}" for k, v in TINY_VOCAB.items()]


def tiny_job(root: Path, train_logs: int = 3, test_logs: int = 1) -> tuple[LabelJob, VocabConfig]:
    """The label job of conftest.TINY_DATA (with `train_logs` training logs, `test_logs` test logs) on the
    data root `root`."""
    data = DataConfig(root=str(root), train=SplitConfig(train_logs), val=SplitConfig(1))
    job = LabelJob(WorldConfig(), ScorerConfig(), FeatureConfig(), data, test_logs=test_logs)
    return job, VocabConfig(**TINY_VOCAB)


def tiny_store(root: Path, split: str = "train") -> Path:
    """The folder of the tiny job's store of `split` under the data root `root` (train and val share one)."""
    return store_location(*tiny_job(root), split)


@pytest.fixture(scope="module")
def store(tiny_data, tmp_path_factory):
    """The shared tiny training store's vocabulary and train split (3 logs, 12 scenes), copied: these tests
    write into their store, and its val split and the test store are left for the data module to label."""
    root = tmp_path_factory.mktemp("store")
    source = tiny_store(tiny_data)
    shutil.copytree(
        source, tiny_store(root), ignore=lambda folder, _: {"val"} if folder == str(source) else ()
    )
    job, vocab_cfg = tiny_job(root)
    split, vocab = open_store_split(job, vocab_cfg, "train")
    return job, vocab_cfg, split, vocab


def test_stored_labels_equal_direct_scoring(store):
    job, _, split, vocab = store
    scene = planned_log(job.world, job.data.seed, "train", 1, job.sim)[2]  # log 1, frame 2 -> scene index 6
    index = 6
    assert split.gather("token", np.array([index]))[0].decode() == scene.token
    result = score(scene, vocab, job.label_scorer)
    entries = np.arange(len(vocab))[None]
    dataset = DenseRewardDataset(split, vocab, PairDrawsConfig())
    for metric in (
        "nc",
        "dac",
        "ddc",
        "tlc",
        "ttc",
        "lk",
        "hc",
        "collision_step",
        "ttc_step",
        "ttc_time",
        "ego_area",
    ):
        stored = dataset.vocab_labels(metric, np.array([index]), entries)[0]
        expected = getattr(result, metric)
        np.testing.assert_array_equal(
            stored, expected.astype(stored.dtype), err_msg=metric
        )  # float32 seconds
    for metric in ("ep", "ep_safe", "pdms", "pdm_score", "epdms", "progress"):
        stored = dataset.vocab_labels(metric, np.array([index]), entries)[0]
        np.testing.assert_allclose(stored, getattr(result, metric), rtol=2**-11, atol=1e-6)  # float16
    human = score(scene, scene.human_poses[None], job.label_scorer)
    assert decode("pdm_score", split.gather("human.pdm_score", np.array([index])))[0] == pytest.approx(
        float(human.pdm_score[0]), abs=5e-4
    )
    for name, value in build_features(scene, job.features).items():
        np.testing.assert_array_equal(split.gather(name, np.array([index]))[0], value, err_msg=name)
    stored_scene = split.scene(index)
    for name, value in scene.to_arrays().items():
        np.testing.assert_array_equal(stored_scene.to_arrays()[name], value, err_msg=name)


def test_dataset_batches(store):
    _, _, split, vocab = store
    dataset = DenseRewardDataset(split, vocab, PairDrawsConfig(decoder_draws=5, selector_draws=3))
    batch = next(iter(dataset.loader(batch_size=4, shuffle=False)))
    assert batch["input/bev_input"].shape == (4, 8, 64, 64)
    assert batch["decoder/trajectory"].shape == (4, 5, 8, 3)
    assert batch["selector/ttc_time"].shape == (4, 3, 40)
    assert batch["decoder/ego_area"].shape == (4, 5, 8, 2)
    index = batch["decoder/index"].numpy()
    np.testing.assert_array_equal(batch["decoder/trajectory"].numpy(), vocab[index][:, :, 4::5])
    nc = decode("nc", split.gather("vocab.nc", np.arange(4)))  # (4, V)
    np.testing.assert_array_equal(batch["decoder/nc"].numpy(), np.take_along_axis(nc, index, axis=1))
    single = dataset[2]
    assert single["input/bev_input"].shape == (8, 64, 64) and single["decoder/index"].shape == (5,)


def test_vocabulary_of_another_size_is_refused(store):
    _, _, split, vocab = store
    with pytest.raises(ValueError, match="cover 256 vocabulary entries, the vocabulary has 128"):
        DenseRewardDataset(split, vocab[:128], PairDrawsConfig())


def test_finished_shard_is_kept(store, capsys):
    job, vocab_cfg, split, _ = store
    shard_file = split.shards[0].path / "shard.json"
    before = shard_file.stat().st_mtime_ns
    label_shard(job, vocab_cfg, "train", ShardSpec(0, 1))
    assert "finished earlier, kept" in capsys.readouterr().out
    assert shard_file.stat().st_mtime_ns == before


def test_two_shards_hold_the_same_scenes_as_one(store, tmp_path):
    job, vocab_cfg, split, _ = store
    job2 = dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(tmp_path)))
    for i in range(2):
        label_shard(job2, vocab_cfg, "train", ShardSpec(i, 2))
    sharded, _ = open_store_split(job2, vocab_cfg, "train")
    assert len(sharded.shards) == 2 and len(sharded) == len(split) == 12
    for name in ("token", "vocab.pdm_score", "vocab.dac", "vocab.ttc_time", "bev_input"):
        np.testing.assert_array_equal(sharded.column(name), split.column(name), err_msg=name)
    with pytest.raises(StoreError, match="sharded as"):
        label_shard(job2, vocab_cfg, "train", ShardSpec(0, 3))


def test_another_configuration_is_never_reused(store, tmp_path):
    job, vocab_cfg, _, _ = store
    other = dataclasses.replace(job, sim=dataclasses.replace(job.sim, lane_keeping_deviation=0.7))
    assert store_fingerprint(other, vocab_cfg, "train") != store_fingerprint(job, vocab_cfg, "train")
    assert store_location(other, vocab_cfg, "train") != store_location(job, vocab_cfg, "train")
    with pytest.raises(StoreError, match="no store for this configuration"):
        open_store_split(other, vocab_cfg, "train")
    # A store folder that holds another configuration's data (copied or renamed) is refused by name.
    src = store_location(job, vocab_cfg, "train")
    dst = store_location(other, vocab_cfg, "train")
    dst.mkdir(parents=True)
    (dst / "manifest.json").write_text((src / "manifest.json").read_text())
    with pytest.raises(StoreError, match=r"differing keys: \['sim.lane_keeping_deviation'\]"):
        open_store_split(other, vocab_cfg, "train")
    with pytest.raises(StoreError, match="another configuration"):
        label_shard(other, vocab_cfg, "train", ShardSpec(0, 1))


@pytest.mark.parametrize(
    "text, message",
    [
        ("3/3", "out of range 0 .. 2"),
        ("a/b", "expected 'i/n'"),
        ("-1/2", "expected 'i/n'"),
        ("0/0", "out of range"),
    ],
)
def test_bad_shard_specs(text, message):
    with pytest.raises(ValueError, match=message):
        ShardSpec.parse(text)


def test_index_with_num_shards_is_a_shard_spec():
    assert ShardSpec.parse(3, 64) == ShardSpec(3, 64) == ShardSpec.parse("3/64")
    with pytest.raises(ValueError, match="index 64 is out of range 0 .. 63"):
        ShardSpec.parse("64", 64)


def test_more_shards_than_logs_is_refused():
    with pytest.raises(ValueError, match="n=5 exceeds the split's 3 logs"):
        ShardSpec(0, 5).logs(3)


@pytest.mark.parametrize("damage", ["truncate", "flip", "delete"])
def test_damaged_files_are_detected_by_name(store, tmp_path, damage):
    job, vocab_cfg, split, _ = store
    root = tmp_path / "root"
    src = store_location(job, vocab_cfg, "train")
    shutil.copytree(src, root / src.name)
    job2 = dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(root)))
    victim = root / src.name / "train" / split.shards[0].path.name / "vocab.ttc_time.npy"
    data = victim.read_bytes()
    if damage == "truncate":
        victim.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        victim.write_bytes(data[:-5] + bytes([data[-5] ^ 1]) + data[-4:])
    else:
        victim.unlink()
    expected = {"truncate": "truncated", "flip": "corrupted", "delete": "missing"}[damage]
    with pytest.raises(StoreError, match=expected) as error:
        open_store_split(job2, vocab_cfg, "train")
    assert str(victim) in str(error.value)


def _copy_store(job: LabelJob, vocab_cfg: VocabConfig, root: Path) -> tuple[LabelJob, Path]:
    src = store_location(job, vocab_cfg, "train")
    shutil.copytree(src, root / src.name)
    return dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(root))), root / src.name


def test_a_swapped_vocabulary_or_foreign_shard_is_refused(store, tmp_path):
    job, vocab_cfg, _, vocab = store
    from flowr2a.data.vocabulary_file import save_vocabulary

    job2, path = _copy_store(job, vocab_cfg, tmp_path / "a")
    save_vocabulary(path / "vocabulary.npy", vocab[::-1].copy(), "another")  # same V, other trajectories
    with pytest.raises(StoreError, match="is not the vocabulary this store was labeled with"):
        open_store_split(job2, vocab_cfg, "train")
    job3, path = _copy_store(job, vocab_cfg, tmp_path / "b")
    record_path = next(path.glob("train/shard_*/shard.json"))
    record = json.loads(record_path.read_text())
    record["fingerprint"] = "0" * 64
    record_path.write_text(json.dumps(record))
    with pytest.raises(StoreError, match="it belongs to another store") as error:
        open_store_split(job3, vocab_cfg, "train")
    assert str(record_path) in str(error.value)


def test_a_consolidation_killed_half_way_is_redone(store, tmp_path, monkeypatch):
    job, vocab_cfg, split, _ = store
    import flowr2a.data.shard_writer as shard_writer

    job2 = dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(tmp_path)))
    real_replace = os.replace

    def die_on_publish(src, dst):
        if str(src).endswith(".staging"):
            raise KeyboardInterrupt("killed while publishing the shard")
        real_replace(src, dst)

    monkeypatch.setattr(shard_writer.os, "replace", die_on_publish)
    with pytest.raises(KeyboardInterrupt):
        label_shard(job2, vocab_cfg, "train", ShardSpec(0, 1))
    monkeypatch.setattr(shard_writer.os, "replace", real_replace)
    path = store_location(job2, vocab_cfg, "train")
    assert list(path.glob("train/*.staging")) and list(path.glob("train/*.partial/log_*.npz"))
    label_shard(job2, vocab_cfg, "train", ShardSpec(0, 1))  # consolidates again, labels nothing
    assert not list(path.glob("train/*.staging")) and not list(path.glob("train/*.partial"))
    again, _ = open_store_split(job2, vocab_cfg, "train")
    for name in ("vocab.ttc_time", "vocab.density", "bev_input"):
        np.testing.assert_array_equal(again.column(name), split.column(name), err_msg=name)


def test_worker_processes_label_the_same_store(store, tmp_path):
    job, vocab_cfg, split, _ = store
    job2 = dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(tmp_path)))
    label_shard(job2, vocab_cfg, "train", ShardSpec(0, 1), num_workers=2)
    pooled, _ = open_store_split(job2, vocab_cfg, "train")
    for name in ("token", "vocab.pdm_score", "vocab.ego_area", "human.epdms", "bev_semantic"):
        np.testing.assert_array_equal(pooled.column(name), split.column(name), err_msg=name)


def test_unfinished_split_names_the_missing_shards_and_ensure_labeled_finishes_it(store, tmp_path, capsys):
    job, vocab_cfg, split, _ = store
    job2 = dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(tmp_path)))
    label_shard(job2, vocab_cfg, "train", ShardSpec(1, 2))
    with pytest.raises(StoreError, match=r"1 of 2 shards are not finished \(\['shard_0000_of_0002'\]"):
        open_store_split(job2, vocab_cfg, "train")
    ensure_labeled(job2, vocab_cfg, ["train"])
    assert "shard_0001_of_0002: finished earlier, kept" in capsys.readouterr().out
    finished, _ = open_store_split(job2, vocab_cfg, "train")
    np.testing.assert_array_equal(finished.column("vocab.pdm_score"), split.column("vocab.pdm_score"))


# ------------------------------------------------------------------------------------ kill and resume
def _label_args(root: Path) -> list[str]:
    """label.py's arguments for the train split of the tiny job (conftest.TINY_DATA) under `root`."""
    return [f"data.root={root}", "split=train", "num_workers=1", f"hydra.run.dir={root}/hydra", *TINY_DATA]


def _tree(store: Path) -> dict[str, bytes]:
    return {str(p.relative_to(store)): p.read_bytes() for p in sorted(store.rglob("*")) if p.is_file()}


def test_split_none_builds_only_the_vocabulary_and_manifest(tmp_path):
    """Of the training store and the test store, which share one vocabulary (the second a copy)."""
    args = [a for a in _label_args(tmp_path) if a != "split=train"] + ["split=none"]
    result = run_script("label.py", *args, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    stores = [next(tmp_path.glob("dense_*")), next(tmp_path.glob("test_*"))]
    for store in stores:
        assert (store / "vocabulary.npy").is_file() and (store / "manifest.json").is_file()
        assert not any((store / split).exists() for split in ("train", "val", "test"))
    assert len({(store / "vocabulary.npy").read_bytes() for store in stores}) == 1


def test_killed_run_resumes_and_matches_an_uninterrupted_run(tiny_data, tmp_path):
    """The uninterrupted run: label.py of the shared tiny store (every split; its train split and the files
    beside the splits are what this run must reproduce)."""
    logs = 3  # conftest.TINY_DATA's training logs
    killed = tmp_path / "killed"
    with open(tmp_path / "killed.err", "w") as errors:
        process = subprocess.Popen(
            [sys.executable, str(ROOT / "label.py"), *_label_args(killed)],
            cwd=ROOT,
            start_new_session=True,  # its own process group: the kill takes any children with it
            stdout=subprocess.DEVNULL,
            stderr=errors,
        )
        deadline = time.time() + 240
        while (
            time.time() < deadline
            and process.poll() is None
            and not list(killed.glob("dense_*/train/*.partial/log_000001.npz"))
        ):
            time.sleep(0.05)
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    chunks = list(killed.glob("dense_*/train/*.partial/log_*.npz"))
    assert chunks, (
        "the run was killed before it wrote a chunk: " + (tmp_path / "killed.err").read_text()[-2000:]
    )
    assert not list(killed.glob("dense_*/train/shard_*/shard.json")), "the run finished before the kill"
    resumed = run_script("label.py", *_label_args(killed), timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"resuming: {len(chunks)} of {logs} logs already labeled" in resumed.stdout
    killed_tree = _tree(tiny_store(killed))
    clean_tree = {k: v for k, v in _tree(tiny_store(tiny_data)).items() if not k.startswith("val/")}
    assert sorted(killed_tree) == sorted(clean_tree)
    differing = [name for name in clean_tree if killed_tree[name] != clean_tree[name]]
    assert not differing, differing
    manifest = json.loads(clean_tree["manifest.json"])
    assert manifest["configs"]["data"]["train"]["num_logs"] == logs


# ------------------------------------------------------------------------------------------ statistics
def test_statistics_agree_with_the_decoded_labels(store):
    from flowr2a.data.statistics import sampled_scores, split_statistics, vocab_metric

    _, _, split, _ = store
    scenes = np.arange(len(split))
    stats = split_statistics(split, scenes, good_score=0.8)
    nc = vocab_metric(split, "nc", scenes)
    assert stats["all"]["violation_share"]["nc"] == pytest.approx(float(np.mean(nc < 1)))
    steps = split.column("vocab.collision_step")
    assert stats["all"]["onset_step_quartiles"]["nc"][1] == pytest.approx(float(np.median(steps[steps >= 0])))
    assert sum(stats[g]["scenes"] for g in stats if g != "all") == len(split)
    pdm = vocab_metric(split, "pdm_score", scenes)
    uniform = sampled_scores(split, scenes, "pdm_score", 0.0, 1e-3, 4000, seed=0)
    assert uniform.mean() == pytest.approx(float(pdm.mean()), abs=0.02)
    balanced = sampled_scores(split, scenes, "pdm_score", 1.0, 1e-3, 4000, seed=0)
    assert np.mean(balanced == 0) < np.mean(uniform == 0)  # the zero spike loses weight


def test_data_stats_writes_its_report(store, tmp_path):
    job, _, _, _ = store
    out = tmp_path / "report"
    args = [f"data.root={job.data.root}", *TINY_DATA, f"out_dir={out}", "example_scenes=1",
            f"hydra.run.dir={tmp_path}/hydra"]  # fmt: skip
    result = run_script("data_stats.py", *args, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert {"README.md", "summary.json", "distributions.png", "sampler_alpha.png"} <= {
        p.name for p in out.iterdir()
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary["all"]["scenes"] == 12
    refused = run_script("data_stats.py", *args, timeout=300)
    assert refused.returncode != 0 and "already holds results" in refused.stderr


@pytest.mark.slow
def test_joblib_multirun_over_shards_equals_one_process(tmp_path):
    """The documented parallel labeling: a Hydra multirun over shards with the joblib launcher."""
    common = [
        "split=train",
        "data.train.num_logs=4",
        "data.val.num_logs=1",
        "evaluation.test_scenes=4",
        "num_workers=1",
        *TINY_VOCAB_OVERRIDES,
    ]
    sharded, single = tmp_path / "sharded", tmp_path / "single"
    subprocess.run(
        [sys.executable, str(ROOT / "label.py"), "-m", *common, f"data.root={sharded}", "shard=0/2,1/2", "hydra/launcher=joblib",
         "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={tmp_path}/sweep"],
        cwd=ROOT, check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    subprocess.run(
        [sys.executable, str(ROOT / "label.py"), *common, f"data.root={single}", f"hydra.run.dir={tmp_path}/run"],
        cwd=ROOT, check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    job, vocab_cfg = tiny_job(sharded, train_logs=4)
    a, _ = open_store_split(job, vocab_cfg, "train")
    b, _ = open_store_split(
        dataclasses.replace(job, data=dataclasses.replace(job.data, root=str(single))), vocab_cfg, "train"
    )
    assert len(a.shards) == 2 and len(b.shards) == 1 and len(a) == len(b) == 16
    for name in ("token", "vocab.pdm_score", "vocab.ttc_time", "vocab.nc", "bev_input", "human.epdms"):
        np.testing.assert_array_equal(a.column(name), b.column(name), err_msg=name)


def test_datamodule_labels_missing_splits_and_serves_batches(store):
    from flowr2a.training.datamodule import DenseRewardDataModule

    job, vocab_cfg, split, _ = store
    module = DenseRewardDataModule(
        job, vocab_cfg, PairDrawsConfig(decoder_draws=4, selector_draws=4), batch_size=5
    )
    module.prepare_data()  # train is labeled; val and the test store (1 log each) are labeled now
    module.setup("fit")
    assert [len(module.datasets[s]) for s in ("train", "val", "test")] == [len(split), 4, 4]
    batch = next(iter(module.train_dataloader()))
    assert batch["input/bev_input"].shape[0] == 5 and batch["decoder/index"].shape == (5, 4)
    with pytest.raises(ValueError, match="batch_size=0"):
        DenseRewardDataModule(job, vocab_cfg, PairDrawsConfig(), batch_size=0)


@pytest.mark.parametrize("damage", ["deleted", "bit_flipped"])
def test_a_damaged_finished_shard_is_set_aside_and_labeled_again(tiny_data, tmp_path, damage, capsys):
    """label.py on a store whose finished shard lost a field file or had one byte changed: it verifies the
    shard as a training run would, moves it aside (never deleted) and labels it again."""
    shutil.copytree(tiny_store(tiny_data), tiny_store(tmp_path))
    job, vocab_cfg = tiny_job(tmp_path)
    shard = tiny_store(tmp_path) / "val" / ShardSpec(0, 1).name
    target = shard / "ttc_time.npy" if (shard / "ttc_time.npy").exists() else sorted(shard.glob("*.npy"))[0]
    if damage == "deleted":
        target.unlink()
    else:
        data = bytearray(target.read_bytes())
        data[-1] ^= 0x01
        target.write_bytes(bytes(data))
    with pytest.raises(StoreError, match=target.name):
        open_store_split(job, vocab_cfg, "val")  # what a training run says of it
    label_shard(job, vocab_cfg, "val", ShardSpec(0, 1))
    out = capsys.readouterr().out
    assert target.name in out and "labeling it again" in out
    aside = [p for p in shard.parent.iterdir() if ".damaged-" in p.name]
    assert len(aside) == 1 and (aside[0] / "shard.json").is_file()  # kept for inspection
    relabeled, _ = open_store_split(job, vocab_cfg, "val")
    original, _ = open_store_split(*tiny_job(tiny_data), "val")
    for name in ("token", "vocab.pdm_score", "vocab.ttc_time"):
        np.testing.assert_array_equal(relabeled.column(name), original.column(name), err_msg=name)


def test_a_labeled_store_is_used_without_writing_to_it(tiny_data, tmp_path):
    """A training run on complete stores (training and test) only reads them (stores on read-only storage
    work): no lock file is created and no file changes."""
    for split in ("train", "test"):
        shutil.copytree(tiny_store(tiny_data, split), tiny_store(tmp_path, split))
    for lock in tmp_path.glob("**/*.lock"):
        lock.unlink()
    files = lambda: {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in tmp_path.glob("**/*")}
    before = files()
    job, vocab_cfg = tiny_job(tmp_path)
    ensure_labeled(job, vocab_cfg, ("train", "val", "test"))
    for split in ("train", "val", "test"):
        open_store_split(job, vocab_cfg, split)
    assert files() == before
