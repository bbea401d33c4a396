"""The labeling pipeline of one split and shard: find or create the split's store (the training store for
train and val, a test store for test: `flowr2a.data.store_keys`), build or check the vocabulary, label the
shard's pending logs with a progress bar, publish the shard. No scheduler of its own: parallel shards are
separate processes (a Hydra multirun with the joblib or submitit launcher, any job array), and within a
process `num_workers` processes label logs side by side."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from flowr2a.config_utils import whole_number
from flowr2a.data.config import DataConfig, ShardSpec, num_test_logs
from flowr2a.data.features import FeatureConfig, feature_specs
from flowr2a.data.label_schema import TTC_TIME_MAX, label_specs
from flowr2a.data.labeling import IDENTIFIER_DTYPES, LabelJob, label_log
from flowr2a.data.shard_writer import ShardWriter
from flowr2a.data.store import (
    SplitStore,
    differing_keys,
    ensure_manifest,
    ensure_sharding,
    open_shard,
    open_split,
)
from flowr2a.data.store_files import StoreError, read_json
from flowr2a.data.store_keys import store_configs, store_fingerprint, store_location
from flowr2a.data.vocabulary import VocabConfig, build_vocabulary
from flowr2a.data.vocabulary_file import (
    load_vocabulary,
    read_sidecar,
    save_vocabulary,
    vocabulary_fingerprint,
)
from flowr2a.file_io import exclusive, sha256_of
from flowr2a.fingerprint import canonical
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scorer import required_steps
from flowr2a.world.config import WorldConfig


def job_from_config(cfg: DictConfig) -> tuple[LabelJob, VocabConfig]:
    """The labeling job of a composed config (strict: unknown keys and bad values fail here), the test
    split's size from `evaluation.test_scenes`."""

    def node(key: str) -> dict:
        return OmegaConf.to_container(cfg[key], resolve=True)

    data_node = node("data")
    data_node["root"] = hydra.utils.to_absolute_path(str(data_node.get("root", DataConfig.root)))
    data = DataConfig.from_dict(data_node)
    world = WorldConfig.from_dict(node("world"))
    test_scenes = whole_number("evaluation.test_scenes", cfg.evaluation.test_scenes)
    job = LabelJob(
        world=world,
        sim=ScorerConfig.from_dict(node("sim")),
        features=FeatureConfig.from_dict(node("features")),
        data=data,
        test_logs=num_test_logs(test_scenes, world.log.frames_per_log),
    )
    return job, VocabConfig.from_dict(node("vocab"))


def field_specs(job: LabelJob, vocab_size: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-scene shape and dtype of every stored field (labels, features, identifiers)."""
    identifiers = {name: ((), dtype) for name, dtype in IDENTIFIER_DTYPES.items()}
    return {**label_specs(vocab_size), **feature_specs(job.features), **identifiers}


def validate_job(job: LabelJob) -> None:
    """Fail before any expensive work if the world cannot be scored as configured."""
    needed = required_steps(job.label_scorer)
    if job.world.log.object_horizon_steps < needed:
        raise ValueError(
            f"world.log.object_horizon_steps={job.world.log.object_horizon_steps}: scoring needs >= {needed} "
            "object steps (the TTC-time projection runs past the 4 s horizon)"
        )
    cap = job.label_scorer.ttc_time_horizon
    if cap > TTC_TIME_MAX:
        raise ValueError(
            f"sim.ttc_time_horizon={cap}: the store keeps ttc_time in uint8 tenths of a second, at most "
            f"{TTC_TIME_MAX:.1f} s"
        )
    frames = job.world.log.frames_per_log
    if frames > np.iinfo(IDENTIFIER_DTYPES["frame_index"]).max + 1:
        raise ValueError(f"world.log.frames_per_log={frames} exceeds what the store's frame_index holds")


def ensure_vocabulary(path: Path, job: LabelJob, vocab_cfg: VocabConfig) -> np.ndarray:
    """The store's vocabulary: made once by the first job (the others wait on the lock), then loaded."""
    target = path / "vocabulary.npy"
    with exclusive(path / "store.lock"):
        if not target.exists():
            vocab_fp = vocabulary_fingerprint(job.world, vocab_cfg)
            vocab = vocabulary_beside(path, vocab_fp)
            if vocab is None:
                vocab = build_vocabulary(job.world, vocab_cfg)
            save_vocabulary(target, vocab, vocab_fp)
    return load_vocabulary(target, expected_size=vocab_cfg.size)


def vocabulary_beside(path: Path, vocab_fp: str) -> np.ndarray | None:
    """The vocabulary of another store of the same root built from the same configs, if one has it: the
    training store and each test store share one (deterministic in its configs, a copy equals a build,
    which costs ~20 s at the default V = 1024 and more at the paper's). A file that does not check is
    passed over."""
    for other in sorted(path.parent.glob("*/vocabulary.npy")):
        try:
            if other.parent != path and read_sidecar(other).get("config_fingerprint") == vocab_fp:
                return load_vocabulary(other)
        except (OSError, ValueError):  # unreadable or corrupted: it is that store's problem, build anew
            continue
    return None


def prepare_store(job: LabelJob, vocab_cfg: VocabConfig, split: str) -> tuple[Path, np.ndarray, str]:
    """The store that holds `split`, created with its vocabulary and manifest if it is new."""
    validate_job(job)
    fp = store_fingerprint(job, vocab_cfg, split)
    path = store_location(job, vocab_cfg, split)
    vocab = ensure_vocabulary(path, job, vocab_cfg)
    manifest = {
        "fingerprint": fp,
        "configs": canonical(store_configs(job, vocab_cfg, split)),
        "vocabulary": {"size": len(vocab), "sha256": sha256_of(path / "vocabulary.npy")},
    }
    ensure_manifest(path, manifest)
    return path, vocab, fp


class LabelPool:
    """Worker processes that label logs side by side, started on first use and shared by every shard and
    split of one command (starting a spawned worker costs its imports, seconds each). The job and the
    vocabulary travel to each worker once, not with every log."""

    def __init__(self, num_workers: int):
        self.num_workers = num_workers
        self._executor: ProcessPoolExecutor | None = None
        self._job = None

    def map_logs(self, job: LabelJob, vocab: np.ndarray, split: str, logs, writer: ShardWriter):
        """Yield once per log labeled and written, in-process for one worker or one log."""
        if self.num_workers <= 1 or len(logs) <= 1:
            for log in logs:
                writer.write_chunk(log, label_log(split, log, vocab, job))
                yield log
            return
        if self._executor is None or self._job != (job, vocab.tobytes()):
            self.close()
            context = multiprocessing.get_context("spawn")  # no fork of a parent holding torch / BLAS threads
            self._executor = ProcessPoolExecutor(
                self.num_workers, mp_context=context, initializer=_start_worker, initargs=(job, vocab)
            )
            self._job = (job, vocab.tobytes())
        futures = [self._executor.submit(_label_and_write, split, log, writer) for log in logs]
        for future in futures:
            yield future.result()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None

    def __enter__(self) -> LabelPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_WORKER: dict = {}  # a labeling worker's job and vocabulary (set once by its initializer)


def _start_worker(job: LabelJob, vocab: np.ndarray) -> None:
    _WORKER.update(job=job, vocab=vocab)


def _label_and_write(split: str, log: int, writer: ShardWriter) -> int:
    writer.write_chunk(log, label_log(split, log, _WORKER["vocab"], _WORKER["job"]))
    return log


def label_shard(
    job: LabelJob,
    vocab_cfg: VocabConfig,
    split: str,
    shard: ShardSpec,
    num_workers: int = 1,
    pool: LabelPool | None = None,
) -> Path:
    """Label (or finish labeling) shard `shard` of `split`; returns the store path. Idempotent. `pool`
    shares worker processes between calls (else `num_workers` of them live for this call)."""
    if pool is not None and num_workers != 1:
        raise ValueError(f"num_workers={num_workers} and a pool: the pool's workers label; give one of them")
    num_logs = job.num_logs(split)
    logs = shard.logs(num_logs)  # validates n against the split before any work
    path, vocab, fp = prepare_store(job, vocab_cfg, split)
    ensure_sharding(path / split, num_logs, shard)
    writer = ShardWriter(path / split, shard, logs)
    if writer.is_finished():
        problem = shard_problem(writer.final, field_specs(job, len(vocab)), fp, job.data.verify_checksums)
        if problem is None:
            print(f"{split} {shard.name}: finished earlier, kept ({writer.final})")
            writer.remove_leftovers()
            return path
        aside = writer.final.with_name(f"{writer.final.name}.damaged-{time.strftime('%Y%m%d-%H%M%S')}")
        writer.final.rename(aside)  # kept for inspection, never deleted
        print(f"{split} {shard.name}: {problem}; moved to {aside}, labeling it again")
        writer = ShardWriter(path / split, shard, logs)
    pending = writer.pending_logs()
    if len(pending) < len(logs):
        print(
            f"{split} {shard.name}: resuming: {len(logs) - len(pending)} of {len(logs)} logs already labeled"
        )
    frames = job.world.log.frames_per_log
    desc = f"label {split} {shard.index}/{shard.count}"
    with (
        LabelPool(num_workers) if pool is None else contextlib.nullcontext(pool) as workers,
        tqdm(
            total=len(logs) * frames, initial=(len(logs) - len(pending)) * frames, desc=desc, unit="scene"
        ) as bar,
    ):
        for _ in workers.map_logs(job, vocab, split, pending, writer):
            bar.update(frames)
    writer.finish(field_specs(job, len(vocab)), fp)
    return path


def shard_problem(shard_dir: Path, specs: dict, fingerprint: str, checksum: bool) -> str | None:
    """Why a finished shard cannot be used (a missing, truncated or changed field file), or None."""
    try:
        open_shard(shard_dir, specs, fingerprint, checksum)
    except StoreError as error:
        return str(error)
    return None


def ensure_labeled(job: LabelJob, vocab_cfg: VocabConfig, splits, num_workers: int = 1) -> dict[str, Path]:
    """Label whatever is missing of `splits` in this process (every shard of the split's recorded sharding,
    or one shard for a new split) — what a first training run calls before it loads data. Returns each
    split's store."""
    paths = {split: store_location(job, vocab_cfg, split) for split in splits}
    # Read without a lock: a labeled store on read-only storage serves runs as it is.
    missing = [split for split in splits if not labeled_already(paths[split], [split])]
    if missing:
        with LabelPool(num_workers) as pool:
            for split in missing:
                record = paths[split] / split / "sharding.json"
                count = read_json(record, "sharding record")["num_shards"] if record.exists() else 1
                for index in range(count):
                    label_shard(job, vocab_cfg, split, ShardSpec(index, count), pool=pool)
    return paths


def labeled_already(path: Path, splits) -> bool:
    """Whether the store at `path` has its manifest, vocabulary and every shard of `splits` finished, read
    without a lock or a write. Their content is verified when a split is opened (`open_store_split`)."""
    if not (path / "manifest.json").is_file() or not (path / "vocabulary.npy").is_file():
        return False
    for split in splits:
        record = path / split / "sharding.json"
        if not record.is_file():
            return False
        count = read_json(record, "sharding record")["num_shards"]
        if not all((path / split / ShardSpec(i, count).name / "shard.json").is_file() for i in range(count)):
            return False
    return True


def available_cores() -> int:
    """The cores this process may use (a SLURM allocation or taskset restricts them)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def open_store_split(job: LabelJob, vocab_cfg: VocabConfig, split: str) -> tuple[SplitStore, np.ndarray]:
    """A labeled split of the store that `job` addresses for it, checked; a clear error if it is not
    complete."""
    fp = store_fingerprint(job, vocab_cfg, split)
    path = store_location(job, vocab_cfg, split)
    if not (path / "manifest.json").exists():
        raise StoreError(
            f"no store for this configuration at {path} (fingerprint {fp[:16]}); label it first: "
            f"python label.py split={split}"
        )
    found = read_json(path / "manifest.json", "store manifest")
    if found.get("fingerprint") != fp:
        keys = differing_keys(found.get("configs", {}), canonical(store_configs(job, vocab_cfg, split)))
        raise StoreError(
            f"{path / 'manifest.json'} has fingerprint {str(found.get('fingerprint'))[:16]}, this configuration "
            f"has {fp[:16]}; differing keys: {keys[:12]}"
        )
    vocab = load_vocabulary(path / "vocabulary.npy", expected_size=vocab_cfg.size)
    if sha256_of(path / "vocabulary.npy") != found["vocabulary"]["sha256"]:
        raise StoreError(
            f"{path / 'vocabulary.npy'} is not the vocabulary this store was labeled with "
            f"(its SHA-256 differs from {path / 'manifest.json'})"
        )
    specs = field_specs(job, len(vocab))
    return open_split(path, split, specs, fp, job.data.verify_checksums), vocab
