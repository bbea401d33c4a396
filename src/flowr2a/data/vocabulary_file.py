"""The vocabulary on disk: `vocabulary.npy` (float32 (V, 40, 3)) and its JSON sidecar `vocabulary.json`
(size, shape, dtype, sha256 of the array bytes, the fingerprint of the configs that built it).

`save_vocabulary` writes the sidecar first and the .npy last, each atomically, so an existing .npy means a
complete pair; `load_vocabulary` checks the array against its sidecar and every error names the file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from flowr2a.data.vocabulary import NUM_POSES, VocabConfig, gtrs_view
from flowr2a.file_io import write_atomically
from flowr2a.fingerprint import fingerprint
from flowr2a.world.config import WorldConfig, legacy_fingerprint_form


def vocabulary_fingerprint(world: WorldConfig, vocab: VocabConfig) -> str:
    """What a vocabulary file is made from: the world (as stores fingerprint it) and the vocabulary config."""
    return fingerprint(world=legacy_fingerprint_form(world), vocab=vocab)


def sidecar_path(path: str | Path) -> Path:
    """The JSON beside a vocabulary file: vocabulary.npy -> vocabulary.json."""
    return Path(path).with_suffix(".json")


def _array_sha256(vocab: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(vocab).tobytes()).hexdigest()


def save_vocabulary(
    path: str | Path, vocab: np.ndarray, config_fingerprint: str, config: dict | None = None
) -> None:
    """vocab (V, 40, 3) -> `path` (.npy, float32) and its JSON sidecar (size, sha256 of the array bytes,
    the fingerprint of the configs that built it and, optionally, those configs).

    Crash safety: each file is written to a temporary file beside it and renamed into place (a reader never
    sees half a file; on an exception the temporary file is removed), and the sidecar is written FIRST, the
    .npy LAST. So the .npy exists only once its sidecar does: a process killed between the two writes
    leaves a sidecar alone, which `load_vocabulary` refuses (FileNotFoundError naming the .npy) and which
    a builder that checks for the .npy (pipeline.ensure_vocabulary) simply rebuilds over. When an existing
    pair is overwritten with a different array, such a kill leaves the new sidecar beside the old .npy,
    which the sidecar's sha256 rejects (ValueError), never a silently mismatched pair. A SIGKILL mid-write
    can leave a hidden `.<name>.tmp<pid>` file behind; nothing reads it.
    """
    path = Path(path)
    vocab = np.ascontiguousarray(vocab, dtype=np.float32)
    gtrs_view(vocab)  # shape check
    meta = {
        "size": int(len(vocab)),
        "shape": list(vocab.shape),
        "dtype": "float32",
        "sha256": _array_sha256(vocab),
        "config_fingerprint": config_fingerprint,
    }
    if config is not None:
        meta["config"] = config
    write_atomically(sidecar_path(path), lambda f: f.write((json.dumps(meta, indent=2) + "\n").encode()))
    write_atomically(path, lambda f: np.save(f, vocab, allow_pickle=False))  # last: its existence = complete


def read_sidecar(path: str | Path) -> dict:
    """The JSON sidecar of vocabulary file `path`; errors name the file."""
    side = sidecar_path(path)
    if not side.is_file():
        raise FileNotFoundError(
            f"vocabulary sidecar {side} is missing (written by save_vocabulary beside {path})"
        )
    try:
        return json.loads(side.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"vocabulary sidecar {side} is unreadable: {e}") from e


def load_vocabulary(path: str | Path, expected_size: int | None = None) -> np.ndarray:
    """The (V, 40, 3) float32 vocabulary at `path`, checked against its sidecar; every error names the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"vocabulary file {path} does not exist (build it with build_vocab.py)")
    meta = read_sidecar(path)
    try:
        vocab = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        raise ValueError(f"vocabulary file {path} is unreadable (truncated or corrupted?): {e}") from e
    if vocab.dtype != np.float32 or vocab.ndim != 3 or vocab.shape[1:] != (NUM_POSES, 3):
        raise ValueError(
            f"vocabulary file {path} holds {vocab.dtype} {vocab.shape}; expected float32 (V, {NUM_POSES}, 3)"
        )
    if _array_sha256(vocab) != meta.get("sha256"):
        raise ValueError(
            f"vocabulary file {path} does not match the sha256 in {sidecar_path(path)}: corrupted"
        )
    if expected_size is not None and len(vocab) != expected_size:
        raise ValueError(
            f"vocabulary file {path} has {len(vocab)} entries; expected {expected_size} (vocab.size)"
        )
    return vocab
