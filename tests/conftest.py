"""Shared tiny configs and session fixtures: one labeled tiny store (3 / 1 / 1 logs, V = 256) and one tiny
FlowR2A run trained and evaluated on it, each made once per session and shared by every test module that
needs them. Both are read-only for the tests; a module that writes into a run store works on its own copy
(`copy_run_store`)."""

from __future__ import annotations

import atexit
import copy
import functools
import multiprocessing
import multiprocessing.forkserver
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

TINY_DATA = [
    "data.train.num_logs=3",
    "data.val.num_logs=1",
    "evaluation.test_scenes=4",
    "vocab.size=256",
    "vocab.source_logs=2",
    "vocab.holdout_logs=1",
]
# A tiny FlowR2A job on that store: 1 + 1 epochs, 4 proposals of 4 steps, one scoring process, one torch
# thread (the test machines share their cores: intra-op threads cost more in contention than they gain).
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
    "threads=1",
]

# The tiny job without what the single-proposal preset of a grid sets (the command line would win), and a
# two-cell Table 4 grid of it (two trainings).
TINY_SINGLE = [o for o in TINY_RUN if not o.startswith(("stages.stage2_epochs", "sampling.num_proposals"))]
TINY_GRID = ["-m", "grid=table4", "seed=0", "cell=reward_score_only,sigma_0"]


def composed(*overrides: str):
    """conf/config.yaml composed with `overrides`, as train.py composes it: an old (renamed) key refused
    first, as train.py refuses it before Hydra parses its command line (each call gets its own copy of the
    one composition per override list: Hydra takes ~0.5 s to compose)."""
    from flowr2a.config_renames import refuse_renamed

    refuse_renamed(overrides)
    return copy.deepcopy(_composition(overrides))


@functools.cache
def _composition(overrides: tuple[str, ...]):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        return compose("config", overrides=list(overrides))


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """One torch thread in the test process: the machines that run the tests share their cores, and the
    models here are small (two threads on a busy core pair made the 150-step overfit several times slower)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# --------------------------------------------------------------------------------------- entry points
# Importing torch, Lightning and Hydra is most of a tiny run (~10 s on a shared core). `run_script` runs a
# script as `python <script> <args>` would, in a fresh process forked from a server (multiprocessing's
# forkserver) that imported the scripts' modules once; a test that kills a script starts a real one instead.
SCRIPTS = ("train", "evaluate", "label", "data_stats", "search")


def _script_server() -> multiprocessing.context.BaseContext:
    if str(ROOT) not in sys.path:  # the server imports the scripts as modules
        sys.path.append(str(ROOT))
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["conftest", *SCRIPTS])
    return context


def _run_as_main(script: str, args: list[str], env: dict, stdout: str, stderr: str) -> None:
    """In the forked process: the caller's environment, fds 1 and 2 to the files, cwd and sys.path[0] the
    repository, then `script` as __main__ with `args`; its SystemExit code (1 for an uncaught exception) is
    the exit code, after the exit handlers an interpreter runs."""
    import runpy

    os.environ.clear()
    os.environ.update(env)
    for fd, path in ((1, stdout), (2, stderr)):
        with open(path, "wb") as file:
            os.dup2(file.fileno(), fd)
    os.chdir(ROOT)
    sys.path.insert(0, str(ROOT))
    sys.argv = [str(ROOT / script), *args]
    try:
        runpy.run_path(str(ROOT / script), run_name="__main__")
    finally:
        atexit._run_exitfuncs()


def pytest_collection_modifyitems(config, items) -> None:
    """Start the script server as soon as a selected test runs scripts: it imports while tests run."""
    if not config.option.collectonly and any(
        getattr(getattr(item, "module", None), "run_script", None) is run_script for item in items
    ):
        _script_server()
        multiprocessing.forkserver.ensure_running()


def run_script(script: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    """`python <script> <args>` in the repository root: its exit code and its output as text."""
    command = [sys.executable, str(ROOT / script), *args]
    with tempfile.TemporaryDirectory() as folder:
        out, err = Path(folder) / "stdout", Path(folder) / "stderr"
        arguments = (script, list(args), dict(os.environ), str(out), str(err))
        process = _script_server().Process(target=_run_as_main, args=arguments)
        process.start()
        process.join(timeout)
        if process.exitcode is None:
            process.kill()
            process.join()
            raise subprocess.TimeoutExpired(command, timeout)
        text = {p: p.read_text(errors="replace") if p.exists() else "" for p in (out, err)}
        return subprocess.CompletedProcess(command, process.exitcode, text[out], text[err])


# ------------------------------------------------------------------------------------ the shared data
@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory) -> Path:
    """The data root of the labeled tiny store (label.py, as a user runs it, TINY_DATA)."""
    root = tmp_path_factory.mktemp("tiny_data")
    result = run_script("label.py", f"data.root={root}", "num_workers=1", f"hydra.run.dir={root / 'label_run'}",
                        *TINY_DATA)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    return root


@dataclass(frozen=True)
class TinyRun:
    data: Path  # the data root (tiny_data)
    runs: Path  # the run store (tracking.root) holding this one run
    run_dir: Path  # the run's folder: run.json, checkpoints/last.ckpt, logs/

    @property
    def checkpoint(self) -> Path:
        return self.run_dir / "checkpoints" / "last.ckpt"


@pytest.fixture(scope="session")
def tiny_run(tiny_data, tmp_path_factory) -> TinyRun:
    """One tiny FlowR2A train + evaluate run (train.py, as a user runs it, TINY_RUN) on the tiny store: stage 1
    (epoch 0) and stage 2 (epoch 1) on 12 training scenes, evaluated on the 4 test scenes."""
    runs = tmp_path_factory.mktemp("tiny_runs")
    run_dir = runs / "tiny_run"
    result = run_script("train.py", f"data.root={tiny_data}", f"tracking.root={runs}", f"hydra.run.dir={run_dir}",
                        *TINY_RUN)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    return TinyRun(tiny_data, runs, run_dir)


def copy_run_store(source: Path, target: Path) -> Path:
    """A copy of the run store `source` at `target` whose records point into the copy (their checkpoints and
    tracking.root), for a module that adds runs to it."""
    shutil.copytree(source, target)
    for record in target.glob("**/run.json"):
        record.write_text(record.read_text().replace(str(source), str(target)))
    return target
