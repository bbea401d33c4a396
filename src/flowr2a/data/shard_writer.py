"""Writing one shard resumably: a chunk file per finished log, then one consolidation into the shard.

A killed run restarts at the first log without a chunk; chunks and shard files appear only complete
(atomic renames), and the finished shard directory appears in one rename after its `shard.json`, so a
finished shard is recognised by that file and never recomputed.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from flowr2a.data.config import ShardSpec
from flowr2a.data.labeling import SCENE_PREFIX
from flowr2a.data.store_files import StoreError, file_record, load_npz, write_json, write_npy, write_npz


class ShardWriter:
    def __init__(self, split_dir: Path, shard: ShardSpec, logs: range):
        self.split_dir, self.shard, self.logs = split_dir, shard, logs
        self.final = split_dir / shard.name
        self.partial = split_dir / f"{shard.name}.partial"

    def is_finished(self) -> bool:
        return (self.final / "shard.json").is_file()

    def chunk_path(self, log_index: int) -> Path:
        return self.partial / f"log_{log_index:06d}.npz"

    def pending_logs(self) -> list[int]:
        return [log for log in self.logs if not self.chunk_path(log).is_file()]

    def write_chunk(self, log_index: int, chunk: dict[str, np.ndarray]) -> None:
        self.partial.mkdir(parents=True, exist_ok=True)
        write_npz(self.chunk_path(log_index), chunk)

    def finish(self, specs: dict[str, tuple[tuple[int, ...], np.dtype]], fingerprint: str) -> None:
        """Consolidate the chunks into the shard's field files, record them, and publish the shard."""
        chunks = [self._load_chunk(log) for log in self.logs]
        tmp = self.split_dir / f"{self.shard.name}.tmp{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        files = {}
        for name, (shape, dtype) in sorted(specs.items()):
            column = np.concatenate([chunk[name] for chunk in chunks])  # (scenes, *shape)
            if column.shape[1:] != shape or column.dtype != dtype:
                raise StoreError(
                    f"field {name}: labeled {column.dtype}{column.shape[1:]}, expected {dtype}{shape}"
                )
            write_npy(tmp / f"{name}.npy", column)
            files[f"{name}.npy"] = file_record(tmp / f"{name}.npy")
        scenes = _renumbered_scenes(chunks)
        if scenes:
            write_npz(tmp / "scenes.npz", scenes, compress=True)  # read scene by scene, not mapped
            files["scenes.npz"] = file_record(tmp / "scenes.npz")
        record = {
            "fingerprint": fingerprint,
            "shard": self.shard.name,
            "logs": [self.logs.start, self.logs.stop],
            "num_scenes": int(sum(len(chunk["log_index"]) for chunk in chunks)),
            "files": files,
        }
        write_json(tmp / "shard.json", record)
        shutil.rmtree(self.final, ignore_errors=True)  # an unrecorded leftover; a finished one returned early
        os.replace(tmp, self.final)
        shutil.rmtree(self.partial, ignore_errors=True)

    def _load_chunk(self, log_index: int) -> dict[str, np.ndarray]:
        path = self.chunk_path(log_index)
        if not path.is_file():
            raise StoreError(f"{path} is missing: log {log_index} of {self.shard.name} was not labeled")
        try:
            return load_npz(path)
        except StoreError as error:
            raise StoreError(f"{error}; delete it and rerun the same command to relabel that log") from error


def _renumbered_scenes(chunks: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Scene arrays keyed `<scene index in the shard>/<field>`."""
    scenes, offset = {}, 0
    for chunk in chunks:
        for key, value in chunk.items():
            if key.startswith(SCENE_PREFIX):
                frame, field = key[len(SCENE_PREFIX) :].split("/", 1)
                scenes[f"{offset + int(frame)}/{field}"] = value
        offset += len(chunk["log_index"])
    return scenes
