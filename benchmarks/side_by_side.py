"""Run one measurement in this checkout and in a baseline checkout (a `git worktree` of an earlier commit),
each in a process of its own, and print both figures with their ratio.

A measurement is a function of this package's benchmarks that only uses APIs both trees have: this
checkout's benchmark script runs as `python <script> --measure <json args>` in the tree's folder with the
tree's `src/` on PYTHONPATH, and prints one JSON object. `git worktree add ../base <commit>` makes a baseline.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def run_in(tree: Path, script: Path, args: dict, timeout: int = 7200) -> dict:
    """The JSON a benchmark's `--measure` mode prints, run with `tree`'s package (its src/ on sys.path)."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(var, None)  # each measurement sets its own thread limits
    command = [sys.executable, str(script), "--measure", json.dumps(args)]
    result = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
    if result.returncode != 0:
        raise RuntimeError(f"measurement in {tree} failed:\n{result.stderr[-4000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def load_average() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def check_baseline(path: str | None) -> Path | None:
    if path is None:
        return None
    tree = Path(path).resolve()
    if not (tree / "src" / "flowr2a").is_dir():
        raise SystemExit(f"--baseline {path}: not a checkout of this project (no src/flowr2a there)")
    return tree


def ratio(before: float, after: float) -> str:
    return f"{before / after:.1f}x" if after > 0 else "-"
