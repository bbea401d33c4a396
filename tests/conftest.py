"""Shared fixtures: one tiny labeled store for every test module that trains (3 / 1 / 1 logs, V = 256)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

TINY_DATA = [
    "data.train.num_logs=3",
    "data.val.num_logs=1",
    "data.test.num_logs=1",
    "vocab.size=256",
    "vocab.source_logs=2",
    "vocab.holdout_logs=1",
]
# A tiny FlowR2A job on that store: 1 + 1 epochs, 4 proposals of 4 steps, one scoring process.
TINY_RUN = [
    *TINY_DATA,
    "stages.stage1_epochs=1",
    "stages.stage2_epochs=1",
    "stages.stage2_vocab_draws=3",
    "stages.stage2_scene_fraction=0.5",
    "batch_size=4",
    "sampling.num_proposals=4",
    "sampling.num_steps=4",
    "stage2_sampling.num_proposals=4",
    "stage2_sampling.num_steps=4",
    "evaluation.batch_size=4",
    "evaluation.latency_scenes=2",
    "label_workers=1",
]


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory) -> Path:
    """The data root of a labeled tiny store (label.py, as a user runs it)."""
    root = tmp_path_factory.mktemp("tiny_data")
    command = [sys.executable, str(ROOT / "label.py"), f"data.root={root}", "num_workers=1",
               f"hydra.run.dir={root / 'label_run'}", *TINY_DATA]  # fmt: skip
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return root


def run_script(script: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    command = [sys.executable, str(ROOT / script), *args]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
