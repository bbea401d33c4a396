"""Writing one shard resumably: a chunk file per finished log, then one consolidation into the shard.

A killed run restarts at the first log without a chunk; chunks and shard files appear only complete
(atomic renames), and the finished shard directory appears in one rename after its `shard.json`, so a
finished shard is recognised by that file and never recomputed. Consolidation runs under the shard's lock:
two processes finishing the same shard (a requeued job, a repeated command) publish it once, and leftovers
of a process killed while consolidating are removed by the next one.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from flowr2a.data.config import ShardSpec
from flowr2a.data.labeling import SCENE_PREFIX
from flowr2a.data.store_files import StoreError, file_record, open_npz, write_json, write_npz
from flowr2a.file_io import exclusive


class ShardWriter:
    def __init__(self, split_dir: Path, shard: ShardSpec, logs: range):
        self.split_dir, self.shard, self.logs = split_dir, shard, logs
        self.final = split_dir / shard.name
        self.partial = split_dir / f"{shard.name}.partial"
        self.staging = split_dir / f"{shard.name}.staging"  # the shard being consolidated
        self.lock = split_dir / f"{shard.name}.lock"

    def is_finished(self) -> bool:
        return (self.final / "shard.json").is_file()

    def chunk_path(self, log_index: int) -> Path:
        return self.partial / f"log_{log_index:06d}.npz"

    def pending_logs(self) -> list[int]:
        return [log for log in self.logs if not self.chunk_path(log).is_file()]

    def write_chunk(self, log_index: int, chunk: dict[str, np.ndarray]) -> None:
        self.partial.mkdir(parents=True, exist_ok=True)
        write_npz(self.chunk_path(log_index), chunk)

    def remove_leftovers(self) -> None:
        """Chunks of a finished shard (e.g. from a worker that outlived its parent) and staging folders."""
        with exclusive(self.lock):
            if self.is_finished():
                shutil.rmtree(self.partial, ignore_errors=True)
            shutil.rmtree(self.staging, ignore_errors=True)

    def finish(self, specs: dict[str, tuple[tuple[int, ...], np.dtype]], fingerprint: str) -> None:
        """Consolidate the chunks into the shard's field files, record them, and publish the shard."""
        with exclusive(self.lock):
            if self.is_finished():  # another process published it while this one labeled
                shutil.rmtree(self.partial, ignore_errors=True)
                return
            shutil.rmtree(self.staging, ignore_errors=True)  # a consolidation killed half way
            self.staging.mkdir(parents=True)
            chunks = [self._chunk(log) for log in self.logs]
            counts = [_num_scenes(path) for path in chunks]
            files = {}
            for name, (shape, dtype) in sorted(specs.items()):
                target = self.staging / f"{name}.npy"
                _write_field(target, name, (sum(counts), *shape), dtype, chunks)
                files[target.name] = file_record(target)
            if _has_scenes(chunks[0]):
                write_npz(self.staging / "scenes.npz", _scene_stream(chunks, counts), compress=True)
                files["scenes.npz"] = file_record(self.staging / "scenes.npz")
            record = {
                "fingerprint": fingerprint,
                "shard": self.shard.name,
                "logs": [self.logs.start, self.logs.stop],
                "num_scenes": sum(counts),
                "files": files,
            }
            write_json(self.staging / "shard.json", record)
            shutil.rmtree(self.final, ignore_errors=True)  # never a finished shard: checked above
            os.replace(self.staging, self.final)
            shutil.rmtree(self.partial, ignore_errors=True)

    def _chunk(self, log_index: int) -> Path:
        path = self.chunk_path(log_index)
        if not path.is_file():
            raise StoreError(f"{path} is missing: log {log_index} of {self.shard.name} was not labeled")
        return path


def _open_chunk(path: Path):
    return open_npz(path, "; delete it and rerun the same command to relabel that log")


def _num_scenes(path: Path) -> int:
    with _open_chunk(path) as chunk:
        return len(chunk["log_index"])


def _has_scenes(path: Path) -> bool:
    with _open_chunk(path) as chunk:
        return any(name.startswith(SCENE_PREFIX) for name in chunk.files)


def _write_field(
    target: Path, name: str, shape: tuple[int, ...], dtype: np.dtype, chunks: list[Path]
) -> None:
    """One field of every chunk, streamed into an .npy of `shape` (scenes first): memory holds one chunk."""
    out = np.lib.format.open_memmap(target, mode="w+", dtype=dtype, shape=shape)
    row = 0
    for path in chunks:
        with _open_chunk(path) as chunk:
            if name not in chunk.files:
                raise StoreError(f"{path} lacks field {name!r} (labeled by another version of the code?)")
            block = chunk[name]
        if block.shape[1:] != shape[1:] or block.dtype != dtype:
            raise StoreError(
                f"{path}: field {name} is {block.dtype}{block.shape[1:]}, expected {dtype}{shape[1:]}"
            )
        out[row : row + len(block)] = block
        row += len(block)
    out.flush()
    del out
    with open(target, "rb+") as f:
        os.fsync(f.fileno())


def _scene_stream(chunks: list[Path], counts: list[int]):
    """(`<scene index in the shard>/<field>`, array) of every stored scene, chunk by chunk."""
    offset = 0
    for path, count in zip(chunks, counts):
        with _open_chunk(path) as chunk:
            for key in chunk.files:
                if key.startswith(SCENE_PREFIX):
                    frame, field = key[len(SCENE_PREFIX) :].split("/", 1)
                    yield f"{offset + int(frame)}/{field}", chunk[key]
        offset += count
