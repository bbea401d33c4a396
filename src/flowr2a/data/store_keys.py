"""What addresses each store: the training data (train and val) and the test split are labeled into stores
keyed apart, so that the test split's size, an evaluation knob (`evaluation.test_scenes`), labels a test
store of its own and never the training data, and a new training size never relabels the test scenes.

    <root>/dense_<fingerprint[:16]>/   train/, val/   the world, label scorer, vocabulary, features and the
                                                      data config's content (its train and val sizes too)
    <root>/test_<fingerprint[:16]>/    test/          the same without the train and val sizes, and the
                                                      number of test logs

Both have the store format of `flowr2a.data.store` (manifest, vocabulary, a folder per split with shards).
The world draws each log from (seed, split, log index), so a larger test store's first scenes are exactly
a smaller one's.
"""

from __future__ import annotations

from pathlib import Path

from flowr2a.data.config import TRAINING_SPLITS, DataConfig
from flowr2a.data.labeling import LabelJob
from flowr2a.data.store import FORMAT_VERSION, store_path
from flowr2a.data.vocabulary import VocabConfig
from flowr2a.fingerprint import canonical, fingerprint
from flowr2a.world.config import legacy_fingerprint_form

VOCAB_REPORT_ONLY = ("holdout_split", "holdout_logs")  # coverage-report settings; they change no label
DATA_NOT_CONTENT = ("root", "verify_checksums")  # where a store lives and how it is read
STORE_PREFIXES = {"train": "dense", "val": "dense", "test": "test"}


def store_configs(job: LabelJob, vocab: VocabConfig, split: str) -> dict:
    """What determines the content of the store holding `split`: not where the store lives, how it is
    read, or which held-out logs the vocabulary's coverage report uses; for the test store, not the
    training data's sizes either."""
    if split not in STORE_PREFIXES:
        raise ValueError(f"unknown split {split!r}; allowed: {list(STORE_PREFIXES)}")
    vocab_content = {k: v for k, v in canonical(vocab).items() if k not in VOCAB_REPORT_ONLY}
    configs = {
        "format_version": FORMAT_VERSION,
        "world": legacy_fingerprint_form(job.world),
        "vocab": vocab_content,
        "sim": job.label_scorer,
        "features": job.features,
        "data": data_content(job.data),
    }
    if split == "test":
        configs["data"] = {k: v for k, v in configs["data"].items() if k not in TRAINING_SPLITS}
        configs["test"] = {"num_logs": job.test_logs}
    return configs


def data_content(data: DataConfig) -> dict:
    """The data config's fields that change what is stored (a new field enters unless listed here)."""
    return {k: v for k, v in canonical(data).items() if k not in DATA_NOT_CONTENT}


def store_fingerprint(job: LabelJob, vocab: VocabConfig, split: str) -> str:
    return fingerprint(**store_configs(job, vocab, split))


def store_location(job: LabelJob, vocab: VocabConfig, split: str) -> Path:
    """The folder of the store that holds `split`."""
    return store_path(job.data.root, store_fingerprint(job, vocab, split), STORE_PREFIXES[split])
