"""Run tracking: run folders distinct for runs started together, records created exclusively, the training
versus inference split of the config, and a run store that refuses corrupt records and keeps failed or
unfinished runs out of the results."""

from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from flowr2a.tracking.knobs import run_fingerprint, split_knobs, training_fingerprint
from flowr2a.tracking.run_dirs import new_run_id
from flowr2a.tracking.run_record import RunRecord
from flowr2a.tracking.run_store import CorruptRecordError, RunStore

ROOT = Path(__file__).resolve().parents[1]


def composed(*overrides: str, hydra: bool = False):
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        return compose("config", overrides=list(overrides), return_hydra_config=hydra)


def _start_run(barrier, root: str, queue) -> None:
    """One 'process that starts a run': resolve Hydra's run folder and create the record in it."""
    cfg = composed(f"tracking.root={root}", hydra=True)
    barrier.wait()  # both processes resolve their folder at the same moment
    run_dir = Path(cfg.hydra.run.dir)
    del cfg.hydra
    RunRecord.create(run_dir, cfg, [], {"training_fingerprint": "t", "run_fingerprint": "r"})
    queue.put(str(run_dir))


def test_two_runs_started_together_get_distinct_folders(tmp_path):
    import flowr2a.tracking.run_dirs  # noqa: F401  (the resolver, as train.py registers it)

    context = multiprocessing.get_context("spawn")
    barrier, queue = context.Barrier(2), context.Queue()
    processes = [context.Process(target=_start_run, args=(barrier, str(tmp_path), queue)) for _ in range(2)]
    for p in processes:
        p.start()
    for p in processes:
        p.join(timeout=120)
    assert [p.exitcode for p in processes] == [0, 0]
    dirs = {queue.get(timeout=5) for _ in range(2)}
    assert len(dirs) == 2 and all(Path(d).parent == tmp_path for d in dirs)
    assert len(RunStore(tmp_path).records) == 2


def test_run_ids_are_time_ordered_and_random():
    ids = [new_run_id() for _ in range(200)]
    assert len(set(ids)) == 200
    assert ids == sorted(ids, key=lambda i: i.rsplit("-", 1)[0])  # microsecond times never go backwards


def test_a_record_never_takes_over_a_folder_that_has_one(tmp_path):
    cfg = composed()
    first = RunRecord.create(
        tmp_path / "run", cfg, ["seed=0"], {"training_fingerprint": "t", "run_fingerprint": "r"}
    )
    with pytest.raises(FileExistsError):
        RunRecord.create(tmp_path / "run", cfg, [], {"training_fingerprint": "x", "run_fingerprint": "y"})
    assert json.loads(first.path.read_text())["training_fingerprint"] == "t"


def test_record_holds_config_overrides_versions_and_status(tmp_path):
    cfg = composed("seed=3")
    record = RunRecord.create(
        tmp_path / "r", cfg, ["seed=3"], {"training_fingerprint": "t", "run_fingerprint": "r"}
    )
    try:
        raise RuntimeError("boom")
    except RuntimeError as error:
        record.fail(error)
    data = json.loads(record.path.read_text())
    assert data["status"] == "failed" and data["seed"] == 3 and data["overrides"] == ["seed=3"]
    assert data["error"]["type"] == "RuntimeError" and "boom" in data["error"]["traceback"]
    assert data["libraries"]["torch"] and data["libraries"]["python"]
    assert set(data["git"]) == {"revision", "dirty"} and data["config"]["sigma"] == 0.05
    assert data["started"] < data["ended"]


def test_inference_knobs_keep_the_training_fingerprint():
    base = composed()
    for override in ("sampling.cfg_scale=2.0", "sampling.num_proposals=8", "sampling.t_min=0.7",
                     "sampling.score_weights.ttc=3.0", "evaluation.split=val"):  # fmt: skip
        other = composed(override)
        assert training_fingerprint(other) == training_fingerprint(base), override
        assert run_fingerprint(other) != run_fingerprint(base), override
    for override in ("sigma=0.02", "pair_draws.alpha=0.3", "reward=score_only", "losses.decoder=20.0",
                     "model.reward_encoder.drop_all=0.2", "stage2_sampling.cfg_scale=2.0", "seed=1"):  # fmt: skip
        assert training_fingerprint(composed(override)) != training_fingerprint(base), override
    for override in ("data.root=/elsewhere", "num_workers=2", "tracking.root=/x", "logger=tensorboard"):
        assert run_fingerprint(composed(override)) == run_fingerprint(base), override


def test_every_config_key_must_be_classified():
    cfg = composed()
    OmegaConf.set_struct(cfg, False)
    cfg.mystery_knob = 1
    with pytest.raises(ValueError, match="mystery_knob"):
        split_knobs(cfg)


def test_a_renamed_key_keeps_the_fingerprints_of_the_runs_stored_before_the_rename():
    """`sampler` became `pair_draws`: a config spelling either gives the same knobs and fingerprints, and
    every committed evidence record (written before the rename: its config has `sampler`) still has the
    fingerprints it was stored with, so report.py and the run store find it."""
    current = composed("pair_draws.alpha=0.3")
    plain = OmegaConf.to_container(current, resolve=True)
    old = OmegaConf.create({("sampler" if k == "pair_draws" else k): v for k, v in plain.items()})
    assert "sampler" in old and "pair_draws" not in old
    assert split_knobs(old) == split_knobs(current) and "sampler" in split_knobs(current)[0]
    assert run_fingerprint(old) == run_fingerprint(current)
    evidence = ROOT / "reports" / "paper" / "evidence"
    records = [json.loads(path.read_text()) for path in evidence.glob("*/run.json")]
    assert len(records) > 100 and all("sampler" in r["config"] for r in records)
    for record in records:
        cfg = OmegaConf.create(record["config"])
        assert training_fingerprint(cfg) == record["training_fingerprint"], record["run_id"]
        assert run_fingerprint(cfg) == record["run_fingerprint"], record["run_id"]


def _write_record(root: Path, name: str, status: str, **fields) -> None:
    (root / name).mkdir(parents=True)
    record = {"run_id": name, "status": status, "started": name, "training_fingerprint": "t",
              "run_fingerprint": name, "config": {"seed": 0}, "metrics": {"selected@all/pdms": 0.5}, **fields}  # fmt: skip
    (root / name / "run.json").write_text(json.dumps(record))


def test_store_keeps_failed_and_unfinished_runs_out_of_the_results(tmp_path):
    _write_record(tmp_path, "a", "done")
    _write_record(tmp_path / "nested" / "deeper", "b", "failed")
    _write_record(tmp_path, "c", "running", metrics=None)
    _write_record(tmp_path, "d", "pruned")
    store = RunStore(tmp_path)
    assert store.frame()["status"].tolist() == ["done", "failed", "running", "pruned"]
    assert store.results()["run_id"].tolist() == ["a"]
    assert store.frame()["metrics.selected@all/pdms"].notna().sum() == 3


@pytest.mark.parametrize("content", ["{not json", json.dumps({"run_id": "x"}), json.dumps({"status": "odd"})])
def test_a_corrupt_record_is_an_error_naming_the_file_and_is_kept(tmp_path, content):
    _write_record(tmp_path, "good", "done")
    bad = tmp_path / "bad" / "run.json"
    bad.parent.mkdir()
    bad.write_text(content)
    with pytest.raises(CorruptRecordError, match=str(bad)):
        RunStore(tmp_path)
    assert bad.read_text() == content and (tmp_path / "good" / "run.json").exists()


def test_a_run_refuses_a_corrupt_store_before_any_work(tmp_path):
    import sys

    sys.path.insert(0, str(ROOT))
    import train

    store, data, run_dir = tmp_path / "runs", tmp_path / "data", tmp_path / "runs" / "new"
    (store / "old").mkdir(parents=True)
    (store / "old" / "run.json").write_text("{truncated")
    run_dir.mkdir()  # as Hydra makes it
    cfg = composed(f"tracking.root={store}", f"data.root={data}")
    with pytest.raises(CorruptRecordError, match="old/run.json"):
        train.run_tracked(cfg, run_dir, [])
    assert not data.exists() and not run_dir.exists()  # nothing labeled, no new folder
    assert (store / "old" / "run.json").read_text() == "{truncated"  # the bad record is kept as it is


def test_a_running_record_is_dead_when_its_process_or_its_heartbeat_is_gone():
    import datetime as dt
    import socket

    from flowr2a.tracking.run_record import STALE_S, is_dead

    now = dt.datetime.now(dt.timezone.utc)
    beat = lambda seconds: (now - dt.timedelta(seconds=seconds)).isoformat()
    elsewhere = {"status": "running", "host": "another-node", "pid": 1}
    assert is_dead({**elsewhere, "heartbeat": beat(STALE_S + 60)}, now).startswith("its heartbeat stopped")
    assert is_dead({**elsewhere, "heartbeat": beat(5)}, now) is None  # beating: alive wherever it runs
    assert is_dead({**elsewhere}, now) is None  # no heartbeat, another host: nothing tells it is dead
    here = {"status": "running", "host": socket.gethostname(), "pid": 2**22 + 12345}  # no such process
    assert "is not running" in is_dead(here, now)
    assert is_dead({**here, "pid": os.getpid()}, now) is None
    assert is_dead({**here, "status": "done"}, now) is None
