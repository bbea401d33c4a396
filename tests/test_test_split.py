"""The test split as an evaluation knob with a store of its own: `evaluation.test_scenes` in whole logs, the
test store keyed apart from the training store (a new training size never relabels it, a new test size
never touches the training store), a larger test store's first scenes equal to a smaller one's field by
field, the fingerprints of the runs stored before the move kept, and a run with more test scenes
re-evaluating the trained model instead of training it again."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_DATA, TINY_RUN, composed, copy_run_store, run_script
from omegaconf import OmegaConf

from flowr2a.data import pipeline
from flowr2a.data.config import SplitConfig, num_test_logs
from flowr2a.data.pipeline import ensure_labeled, field_specs, job_from_config, open_store_split
from flowr2a.data.store_keys import store_fingerprint, store_location
from flowr2a.evaluation.proposal_metrics import EvaluationConfig
from flowr2a.fingerprint import fingerprint
from flowr2a.tracking.knobs import fingerprints_of, split_knobs

# What `python train.py <overrides>` fingerprinted before the test split left `data` (first 8 hex digits of
# the training and the run fingerprint): the default models of the committed study.
FINGERPRINTS_BEFORE = [
    ((), ("c1d69541", "8fe01e76")),
    (("model=hydra_mdp",), ("8c458b1a", "a0364ca7")),
    (("reward=score_only",), ("87c4258f", "bc57bff1")),
    (("sigma=0",), ("b900f715", "3fe86026")),
]


def short(cfg) -> tuple[str, str]:
    both = fingerprints_of(cfg)
    return both["training_fingerprint"][:8], both["run_fingerprint"][:8]


def written_before_the_move(cfg, test_logs: int = 50):
    """`cfg` as a record stored before the move spells it: `data.test.num_logs`, no `evaluation.test_scenes`."""
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain["data"]["test"] = {"num_logs": test_logs}
    del plain["evaluation"]["test_scenes"]
    return OmegaConf.create(plain)


# --------------------------------------------------------------------------------------------- the knob
WHOLE_LOGS = r"must be a positive multiple of world.log.frames_per_log"


@pytest.mark.parametrize(
    "scenes, frames, message",
    [
        (6, 4, rf"evaluation.test_scenes=6 {WHOLE_LOGS}=4 \(the test split takes whole logs\), e.g. 4 or 8"),
        (0, 4, rf"evaluation.test_scenes=0 {WHOLE_LOGS}=4"),
        (-8, 4, rf"evaluation.test_scenes=-8 {WHOLE_LOGS}=4"),
        (200, 3, rf"evaluation.test_scenes=200 {WHOLE_LOGS}=3 .* e.g. 198 or 201"),
    ],
)
def test_a_test_size_of_part_of_a_log_is_named(scenes, frames, message):
    with pytest.raises(ValueError, match=message):
        num_test_logs(scenes, frames)


def test_the_test_size_counts_whole_logs():
    assert num_test_logs(200, 4) == 50 and num_test_logs(12000, 4) == 3000 and num_test_logs(6, 3) == 2
    with pytest.raises(ValueError, match=r"evaluation.test_scenes=0 must be >= 1"):
        EvaluationConfig(test_scenes=0)


def test_the_old_spellings_message_counts_the_default_frames_per_log():
    from flowr2a.config_renames import DEFAULT_FRAMES_PER_LOG
    from flowr2a.world.config import LogConfig

    assert LogConfig().frames_per_log == DEFAULT_FRAMES_PER_LOG


def test_label_refuses_a_test_size_of_part_of_a_log_before_any_work(tmp_path):
    result = run_script("label.py", "split=test", "evaluation.test_scenes=6", f"data.root={tmp_path / 'data'}",
                        f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    assert result.returncode != 0 and "evaluation.test_scenes=6 must be a positive multiple" in result.stderr
    assert not (tmp_path / "data").exists()


# ------------------------------------------------------------------------------------------ the keying
def test_the_test_store_is_keyed_by_its_size_and_never_by_the_training():
    job, vocab = job_from_config(composed(*TINY_DATA))
    key = lambda j, split: store_fingerprint(j, vocab, split)
    more_training = dataclasses.replace(job, data=dataclasses.replace(job.data, train=SplitConfig(4)))
    assert key(more_training, "test") == key(job, "test") and key(more_training, "train") != key(job, "train")
    more_test = dataclasses.replace(job, test_logs=2)
    assert key(more_test, "train") == key(job, "train") and key(more_test, "test") != key(job, "test")
    assert key(job, "val") == key(job, "train")
    elsewhere = dataclasses.replace(job.data, root="/elsewhere", verify_checksums=False)
    assert key(dataclasses.replace(job, data=elsewhere), "test") == key(job, "test")
    for content in ({"seed": 1}, {"label_ep_normalisation": "pairwise"}, {"store_scenes": False}):
        other = dataclasses.replace(job, data=dataclasses.replace(job.data, **content))
        assert key(other, "test") != key(job, "test"), content
    scorer = dataclasses.replace(job, sim=dataclasses.replace(job.sim, lane_keeping_deviation=0.7))
    assert key(scorer, "test") != key(job, "test")
    # Knobs of training alone (the pair draws, sigma, the seed of the model) are no part of a label job.
    training, _ = job_from_config(composed(*TINY_DATA, "pair_draws.alpha=0.3", "sigma=0", "seed=3"))
    assert key(training, "test") == key(job, "test") and key(training, "train") == key(job, "train")
    names = {split: store_location(job, vocab, split).name for split in ("train", "test")}
    assert names["train"].startswith("dense_") and names["test"].startswith("test_")


@pytest.fixture(scope="module")
def data_root(tiny_data, tmp_path_factory) -> Path:
    """A copy of the shared tiny stores (the training store and the 4-scene test store): tests write here."""
    root = tmp_path_factory.mktemp("test_split_data")
    for store in tiny_data.glob("*_*"):
        if (store / "manifest.json").is_file():
            shutil.copytree(store, root / store.name)
    return root


def files_of(store: Path) -> dict:
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(store.rglob("*"))}


def test_a_new_training_size_reads_the_test_store_as_it_is(data_root):
    job, vocab = job_from_config(composed(*TINY_DATA, f"data.root={data_root}", "data.train.num_logs=4"))
    test_store = store_location(job, vocab, "test")
    before = files_of(test_store)
    assert ensure_labeled(job, vocab, ["test"])["test"] == test_store
    assert files_of(test_store) == before and len(open_store_split(job, vocab, "test")[0]) == 4


def test_a_larger_test_store_begins_with_the_smaller_ones_scenes(data_root, monkeypatch):
    """8 test scenes label a store of their own (with the training store's vocabulary, copied, not built
    again) whose first 4 scenes are the 4-scene store's in every stored field and scene array; the training
    store is left as it is."""
    job, vocab = job_from_config(composed(*TINY_DATA, f"data.root={data_root}"))
    training = files_of(store_location(job, vocab, "train"))

    def no_build(*args):
        raise AssertionError("the vocabulary was built again: the training store's was there to copy")

    monkeypatch.setattr(pipeline, "build_vocabulary", no_build)
    larger = dataclasses.replace(job, test_logs=2)
    paths = ensure_labeled(larger, vocab, ["test"])
    assert paths["test"] != store_location(job, vocab, "test")
    assert files_of(store_location(job, vocab, "train")) == training
    small, _ = open_store_split(job, vocab, "test")
    large, _ = open_store_split(larger, vocab, "test")
    assert (len(small), len(large)) == (4, 8)
    first = np.arange(len(small))
    for name in field_specs(job, vocab.size):
        np.testing.assert_array_equal(large.gather(name, first), small.column(name), err_msg=name)
    for index in first:
        ours, theirs = large.scene(int(index)).to_arrays(), small.scene(int(index)).to_arrays()
        assert sorted(ours) == sorted(theirs)
        for name in ours:
            np.testing.assert_array_equal(ours[name], theirs[name], err_msg=f"scene {index}: {name}")


# ------------------------------------------------------------------------------------- the fingerprints
@pytest.mark.parametrize("overrides, expected", FINGERPRINTS_BEFORE)
def test_a_default_run_keeps_the_fingerprints_it_had_before_the_move(overrides, expected):
    assert short(composed(*overrides)) == expected
    assert short(composed(*overrides, "evaluation.test_scenes=200")) == expected


def test_a_larger_test_split_changes_the_run_fingerprint_alone():
    default = short(composed())
    for scenes in (2000, 12000, 4):
        training, run = short(composed(f"evaluation.test_scenes={scenes}"))
        assert training == default[0] and run != default[1], scenes
    # The scenes of the old 50 logs, whatever a log holds, are the form the stored runs were hashed in.
    two_frames = composed("world.log.frames_per_log=2", "evaluation.test_scenes=100")
    assert fingerprints_of(two_frames) == fingerprints_of(written_before_the_move(two_frames))


def test_a_record_written_before_the_move_refingerprints_to_what_it_stored():
    """An old record's config (`data.test`, no `evaluation.test_scenes`) is hashed as it was: at 50 logs
    it is the default run of now, at another size its knobs as they stood (the committed evidence, every
    record at 50 logs, is checked in test_tracking)."""
    now = composed()
    assert fingerprints_of(written_before_the_move(now)) == fingerprints_of(now)
    old = written_before_the_move(now, test_logs=1)
    training, inference = split_knobs(old)
    assert training["data"]["test"] == {"num_logs": 1} and "test_scenes" not in inference["evaluation"]
    assert fingerprints_of(old) == {
        "training_fingerprint": fingerprint(training=training),
        "run_fingerprint": fingerprint(training=training, inference=inference),
    }


def test_the_knobs_show_the_test_size_the_run_used():
    """The MLflow params (`split_knobs`) hold evaluation.test_scenes, not the legacy form's constant."""
    training, inference = split_knobs(composed("evaluation.test_scenes=2000"))
    assert "test" not in training["data"] and inference["evaluation"]["test_scenes"] == 2000


def test_an_old_records_config_builds_its_run_again(tmp_path):
    """What the BEV pictures of a stored run do: its config from before the move opens a test store of its
    own size."""
    from flowr2a.app.build import build_data

    old = written_before_the_move(composed(*TINY_DATA, f"data.root={tmp_path}"), test_logs=3)
    job, _, _, evaluation = build_data(old)
    assert job.test_logs == 3 and evaluation.test_scenes == 12
    assert not any(tmp_path.iterdir())  # nothing labeled


def test_the_cost_model_prices_an_old_record_like_a_run_of_now():
    from flowr2a.study.costs import evaluation_key

    now = OmegaConf.to_container(composed(), resolve=True)
    old = OmegaConf.to_container(written_before_the_move(composed()), resolve=True)
    assert evaluation_key(old) == evaluation_key(now)
    assert evaluation_key(now) != evaluation_key(
        {**now, "evaluation": {**now["evaluation"], "test_scenes": 400}}
    )


# ---------------------------------------------------------------------------------- reuse, end to end
@pytest.fixture(scope="module")
def runs(tiny_run, tmp_path_factory) -> Path:
    """A copy of the tiny run's store (its model trained and evaluated on 4 test scenes)."""
    return copy_run_store(tiny_run.runs, tmp_path_factory.mktemp("test_split_runs") / "runs")


def test_more_test_scenes_reevaluate_the_trained_model(tiny_run, runs, data_root, tmp_path):
    trained_dir = runs / tiny_run.run_dir.name
    trained = json.loads((trained_dir / "run.json").read_text())
    run_dir = runs / "more_scenes"
    result = run_script("train.py", f"data.root={data_root}", f"tracking.root={runs}", f"hydra.run.dir={run_dir}",
                        *TINY_RUN, "evaluation.test_scenes=8")  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "reusing the model of run" in result.stdout
    record = json.loads((run_dir / "run.json").read_text())
    assert record["training"]["status"] == "reused" and record["training"]["from_run"] == trained["run_id"]
    assert record["training_fingerprint"] == trained["training_fingerprint"]
    assert record["run_fingerprint"] != trained["run_fingerprint"] and record["metrics"]["scenes"] == 8
    assert not (run_dir / "checkpoints").exists()  # nothing trained
    # The first batch (4 scenes, the same noise) evaluates as in the 4-scene run.
    ours, theirs = (np.load(folder / "scene_metrics.npz") for folder in (run_dir, trained_dir))
    np.testing.assert_array_equal(ours["selected@all/pdms"][:4], theirs["selected@all/pdms"])


def test_points_of_two_test_sizes_read_their_own_stores_in_one_process(runs, data_root, tmp_path):
    from flowr2a.app.point_runs import compose_point, run_points

    common = [*TINY_RUN, f"data.root={data_root}", f"tracking.root={runs}", "sampling.cfg_scale=2.0"]
    points = [
        compose_point([*common, f"evaluation.test_scenes={n}"], tmp_path / f"point_{n}") for n in (4, 8)
    ]
    records = run_points(points)
    assert [r["metrics"]["scenes"] for r in records] == [4.0, 8.0]
    assert all(r["training"]["status"] == "reused" for r in records)
    assert (
        len({r["training_fingerprint"] for r in records}) == 1
        and len({r["run_fingerprint"] for r in records}) == 2
    )
