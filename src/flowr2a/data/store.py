"""The dataset store: one directory per labeling configuration, memory-mapped for training.

    <root>/<prefix>_<fingerprint[:16]>/   dense_: the training data (train, val); test_: the test split
        manifest.json        fingerprint, the configs it was made from, the vocabulary's SHA-256
        vocabulary.npy       (V, 40, 3) float32 (+ vocabulary.json)
        <split>/sharding.json        the split's number of logs and shards, fixed by the first labeling run
        <split>/shard_iiii_of_nnnn/  one .npy per field with a leading scene axis, scenes.npz, shard.json
        <split>/shard_iiii_of_nnnn.partial/   per-log chunks of an unfinished shard (resume from these)

A store is addressed by the fingerprint of everything that determines its content, so data made under
another configuration lands elsewhere and is never mixed in; opening a store checks the fingerprint, the
completeness of every shard and the size (and SHA-256) of every file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flowr2a.data.config import ShardSpec
from flowr2a.data.store_files import StoreError, open_npy, read_json, verify_file, write_json
from flowr2a.file_io import exclusive
from flowr2a.world.scene import Scene

FORMAT_VERSION = 1


def store_path(root: str | Path, fingerprint: str, prefix: str) -> Path:
    """`prefix` names which store it is (`flowr2a.data.store_keys.STORE_PREFIXES`)."""
    return Path(root) / f"{prefix}_{fingerprint[:16]}"


def differing_keys(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested dicts (for mismatch messages)."""
    keys = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            keys += differing_keys(va, vb, f"{prefix}{key}.")
        elif va != vb:
            keys.append(f"{prefix}{key}")
    return keys


def ensure_manifest(path: Path, manifest: dict) -> None:
    """Write the manifest of a new store, or check that an existing store was made from the same configs."""
    target = path / "manifest.json"
    with exclusive(path / "store.lock"):
        if not target.exists():
            write_json(target, manifest)
            return
    check_manifest(read_json(target, "store manifest"), manifest, target)


def check_manifest(found: dict, expected: dict, where: Path) -> None:
    if found != expected:
        keys = differing_keys(found, expected)
        raise StoreError(
            f"{where} was made from another configuration (fingerprint {found.get('fingerprint', '?')[:16]}, "
            f"expected {expected.get('fingerprint', '?')[:16]}); differing keys: {keys[:12]}. "
            "Label a new store (a different data.root or the default per-fingerprint folder) instead of reusing it."
        )


def ensure_sharding(split_dir: Path, num_logs: int, shard: ShardSpec) -> None:
    """The first run of a split fixes its shard count; later runs must use the same n."""
    target = split_dir / "sharding.json"
    wanted = {"num_logs": num_logs, "num_shards": shard.count}
    with exclusive(split_dir / "sharding.lock"):  # two first jobs with different n: one of them fails
        if not target.exists():
            write_json(target, wanted)
    found = read_json(target, "sharding record")
    if found != wanted:
        raise StoreError(
            f"{target}: split was sharded as {found}, this run asks for {wanted}; "
            f"use shard=i/{found['num_shards']} with the same data config"
        )


@dataclass
class Shard:
    """One finished shard, memory-mapped: `arrays[name]` has a leading (scenes,) axis."""

    path: Path
    arrays: dict[str, np.ndarray]
    num_scenes: int
    # The scene archive stays open with an index of its members per scene: opening a zip of ~30k members
    # re-reads its whole directory (0.16 s), which would cost more than scoring the scene.
    _archive: np.lib.npyio.NpzFile | None = field(default=None, init=False, repr=False, compare=False)
    _members: dict[str, list[str]] | None = field(default=None, init=False, repr=False, compare=False)

    def scene(self, local_index: int) -> Scene:
        archive, members = self._scene_archive()
        prefix = f"{local_index}/"  # members are read lazily: this scene's only
        return Scene.from_arrays({k[len(prefix) :]: archive[k] for k in members.get(prefix, ())})

    def _scene_archive(self) -> tuple[np.lib.npyio.NpzFile, dict[str, list[str]]]:
        if self._archive is None:
            path = self.path / "scenes.npz"
            if not path.exists():
                raise StoreError(f"{path} is missing: this store was labeled with data.store_scenes=false")
            self._archive = np.load(path, allow_pickle=False)
            self._members = {}
            for key in self._archive.files:
                self._members.setdefault(key[: key.index("/") + 1], []).append(key)
        return self._archive, self._members

    def __getstate__(self):  # an open file does not travel to DataLoader workers; each reopens its own
        return {**self.__dict__, "_archive": None, "_members": None}


def open_shard(
    path: Path, specs: dict[str, tuple[tuple[int, ...], np.dtype]], fingerprint: str, checksum: bool
) -> Shard:
    record = read_json(path / "shard.json", "shard record")
    if record.get("fingerprint") != fingerprint:
        raise StoreError(
            f"{path / 'shard.json'} was labeled under fingerprint {str(record.get('fingerprint'))[:16]}, "
            f"not this store's {fingerprint[:16]}: it belongs to another store"
        )
    n = record["num_scenes"]
    for name, file_record in record["files"].items():
        verify_file(path / name, file_record, checksum)
    missing = sorted(set(specs) - {name[: -len(".npy")] for name in record["files"]})
    if missing:
        raise StoreError(f"{path} lacks fields {missing}")
    arrays = {
        name: open_npy(path / f"{name}.npy", (n, *shape), dtype) for name, (shape, dtype) in specs.items()
    }
    return Shard(path, arrays, n)


class SplitStore:
    """All shards of one split; scenes are numbered shard by shard, log by log, frame by frame."""

    def __init__(self, shards: list[Shard]):
        self.shards = shards
        self.offsets = np.cumsum([0] + [s.num_scenes for s in shards])  # (n_shards + 1,)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def locate(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        index = np.asarray(index)
        if index.size and (index.min() < 0 or index.max() >= len(self)):
            bad = index[(index < 0) | (index >= len(self))][0]
            raise IndexError(f"scene index {bad} is out of range 0 .. {len(self) - 1}")
        shard = np.searchsorted(self.offsets, index, side="right") - 1
        return shard, index - self.offsets[shard]

    def gather(self, name: str, index: np.ndarray) -> np.ndarray:
        """`name` of scenes `index` (B,) -> (B, ...) in memory."""
        shard, local = self.locate(index)
        first = self.shards[0].arrays[name]
        out = np.empty((len(local), *first.shape[1:]), dtype=first.dtype)
        for s in np.unique(shard):
            rows = shard == s
            out[rows] = self.shards[s].arrays[name][local[rows]]
        return out

    def gather_entries(self, name: str, index: np.ndarray, entries: np.ndarray) -> np.ndarray:
        """Entries (B, n) along the vocabulary axis of `name` for scenes `index` (B,) -> (B, n, ...);
        reads only those elements of the memory map."""
        shard, local = self.locate(index)
        first = self.shards[0].arrays[name]
        out = np.empty((*entries.shape, *first.shape[2:]), dtype=first.dtype)
        for s in np.unique(shard):
            rows = shard == s
            out[rows] = self.shards[s].arrays[name][local[rows][:, None], entries[rows]]
        return out

    def column(self, name: str) -> np.ndarray:
        """`name` of every scene (N, ...) in memory."""
        return np.concatenate([s.arrays[name] for s in self.shards])

    def scene(self, index: int) -> Scene:
        shard, local = self.locate(np.array([index]))
        return self.shards[int(shard[0])].scene(int(local[0]))


def open_split(
    path: Path,
    split: str,
    specs: dict[str, tuple[tuple[int, ...], np.dtype]],
    fingerprint: str,
    checksum: bool,
) -> SplitStore:
    split_dir = path / split
    sharding = read_json(split_dir / "sharding.json", f"split {split!r} of the store")
    count = sharding["num_shards"]
    names = [ShardSpec(i, count).name for i in range(count)]
    unfinished = [n for n in names if not (split_dir / n / "shard.json").is_file()]
    if unfinished:
        raise StoreError(
            f"{split_dir}: {len(unfinished)} of {count} shards are not finished ({unfinished[:4]} ...); "
            f"run the labeling for them (python label.py split={split} shard=i/{count})"
        )
    return SplitStore([open_shard(split_dir / n, specs, fingerprint, checksum) for n in names])
