"""File-level safety of the store: deterministic archives, checksums and verification, written atomically
(`flowr2a.file_io`). Archives are written with a fixed zip timestamp so that equal content gives equal
bytes (a resumed labeling run is compared byte for byte).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from flowr2a.file_io import sha256_of, write_atomically


class StoreError(RuntimeError):
    """A missing, truncated, corrupted or mismatched store file; the message names the file."""


def write_npz(
    path: Path, arrays: dict[str, np.ndarray] | Iterable[tuple[str, np.ndarray]], compress: bool = False
) -> None:
    """An .npz (readable by np.load) with fixed member timestamps, atomically; `arrays` may be a stream of
    (name, array) pairs so that a large archive is never held in memory whole."""
    items = arrays.items() if isinstance(arrays, dict) else arrays
    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED

    def write(f):
        with zipfile.ZipFile(f, "w", compression=compression, allowZip64=True) as archive:
            for name, array in items:
                info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = compression
                with archive.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)

    write_atomically(path, write)


def write_json(path: Path, content: dict) -> None:
    text = json.dumps(content, indent=2, sort_keys=True) + "\n"
    write_atomically(path, lambda f: f.write(text.encode()))


def read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise StoreError(f"{what} {path} is missing")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise StoreError(f"{what} {path} is not valid JSON (truncated or corrupted): {error}") from error


def open_npz(path: Path, remedy: str = "") -> np.lib.npyio.NpzFile:
    """An .npz opened lazily (members are read on access), or a StoreError naming the file if it is
    unreadable; `remedy` is appended to the message."""
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise StoreError(f"{path} is unreadable (truncated or corrupted): {error}{remedy}") from error


def file_record(path: Path) -> dict:
    return {"bytes": path.stat().st_size, "sha256": sha256_of(path)}


def verify_file(path: Path, record: dict, checksum: bool) -> None:
    """Raise a StoreError naming `path` if it is missing, of another size, or (checksum) altered."""
    if not path.is_file():
        raise StoreError(f"{path} is missing")
    size = path.stat().st_size
    if size != record["bytes"]:
        raise StoreError(f"{path} has {size} bytes, the shard record says {record['bytes']} (truncated?)")
    if checksum and sha256_of(path) != record["sha256"]:
        raise StoreError(f"{path} does not match its SHA-256 in the shard record (corrupted)")


def open_npy(path: Path, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """Memory-map an .npy and check it holds `shape` / `dtype`."""
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as error:
        raise StoreError(f"{path} is unreadable (truncated or corrupted): {error}") from error
    if array.shape != shape or array.dtype != dtype:
        raise StoreError(f"{path} holds {array.dtype}{array.shape}; expected {dtype}{shape}")
    return array
