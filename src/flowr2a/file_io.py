"""Generic file helpers every layer uses: atomic writes, a cross-process lock, a file's checksum.

A file only ever appears under its final name complete (written to a temporary name, flushed, renamed), so a
killed process leaves temporaries, never a plausible partial file.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


@contextlib.contextmanager
def exclusive(lock_path: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on `lock_path` (created if needed): concurrent jobs (shards of one
    store, runs of one grid, searches of one study) serialise the few steps that create or publish shared
    files. flock works across processes of one machine and, on Linux, across NFS clients (as fcntl
    byte-range locks)."""
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def write_atomically(path: Path, write: Callable[[object], None]) -> None:
    """`write(file)` into a temporary sibling, flush it to disk, then rename it to `path`; on any error the
    temporary is removed, so `path` is either absent, the old file, or the complete new one."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def sqlite_file(url: str) -> Path | None:
    """The database file of a `sqlite:///` URL (MLflow's or Optuna's store; its query string dropped), None
    for any other URL."""
    return Path(url.removeprefix("sqlite:///").partition("?")[0]) if url.startswith("sqlite:///") else None
