"""Run a study plan on this machine: label the data once, then `jobs` processes side by side (trainings first,
longest first; each model's inference-only points as soon as the model exists), one progress bar with an
ETA over the whole study, each task's output in a log file of its own.

Every task is a plain command (`python train.py -m <point>` or `python -m flowr2a.app.point_runs <spec>`)
that records its runs in the run store itself, so a study cut off anywhere resumes by running it again:
finished points are skipped, a cut-off training resumes from its last checkpoint.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from flowr2a.app.build import build_data
from flowr2a.data.config import SPLITS
from flowr2a.data.pipeline import ensure_labeled
from flowr2a.data.store_keys import store_fingerprint
from flowr2a.study.plan import StudyPlan, Task
from flowr2a.tracking.run_dirs import new_run_id

ROOT = Path(__file__).resolve().parents[3]
POLL_SECONDS = 1.0


@dataclass
class Running:
    task: Task
    process: subprocess.Popen
    log: Path
    started: float


def label_once(plan: StudyPlan, workers: int) -> None:
    """Label every store the plan's tasks read, before any task starts (parallel trainings would otherwise
    label the same store side by side): the training store of each task, the test store of each of its
    points' test split sizes."""
    seen = set()
    for task in plan.tasks:
        for cfg in task.configs:
            job, data, _, _ = build_data(cfg)
            keys = {split: store_fingerprint(job, data.vocab_cfg, split) for split in SPLITS}
            missing = [split for split, key in keys.items() if key not in seen]
            seen.update(keys.values())
            if missing:
                ensure_labeled(job, data.vocab_cfg, missing, workers)


def task_command(task: Task, log_dir: Path, root: Path, threads: int) -> list[str]:
    """The command of a task, with bookkeeping knobs only (threads, workers) added to its points' own."""
    bookkeeping = [f"threads={threads}", "label_workers=1"]
    if task.kind == "train":
        return [sys.executable, str(ROOT / "train.py"), "-m", *task.points[0].overrides, *bookkeeping]
    spec = [
        {
            "overrides": [*point.overrides, *bookkeeping],
            "run_dir": str(root / "study" / point.grid / new_run_id()),
        }
        for point in task.points
    ]
    path = log_dir / f"{task.model[:16]}-{new_run_id()}.json"
    path.write_text(json.dumps(spec, indent=2))
    return [sys.executable, "-m", "flowr2a.app.point_runs", str(path)]


def run_plan(plan: StudyPlan, jobs: int, threads: int, root: Path, log_dir: Path) -> list[tuple[Task, Path]]:
    """Run every task of the plan; returns the failed tasks with their logs."""
    log_dir.mkdir(parents=True, exist_ok=True)
    queue = list(plan.trainings) + list(plan.evaluations)
    untrained = {task.model for task in plan.trainings}
    running: list[Running] = []
    failed: list[tuple[Task, Path]] = []
    finished, started = 0.0, 0
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    with tqdm(total=round(plan.estimate), desc="study", unit="s", bar_format=_BAR) as bar:
        while queue or running:
            for task in [t for t in queue if _ready(t, untrained)][: jobs - len(running)]:
                queue.remove(task)
                started += 1
                log = log_dir / f"{new_run_id()}-{started:03d}-{task.kind}-{task.model[:12]}.log"
                with log.open("w") as out:
                    command = task_command(task, log_dir, root, threads)
                    out.write(" ".join(command) + "\n")
                    out.flush()
                    # In the caller's directory, like label_once: relative paths (data.root=...) name
                    # the same folders in every task.
                    process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env)
                running.append(Running(task, process, log, time.monotonic()))
            time.sleep(POLL_SECONDS)
            for job in [r for r in running if r.process.poll() is not None]:
                running.remove(job)
                finished += job.task.estimate
                if job.task.kind == "train":
                    untrained.discard(job.task.model)
                if job.process.returncode != 0:
                    failed.append((job.task, job.log))
                    queue = _drop_dependents(queue, job.task, job.log, failed)
            now = time.monotonic()
            # Running tasks count up to 95 % of their estimate, so the bar moves and the ETA stays honest.
            bar.n = round(finished + sum(min(now - r.started, 0.95 * r.task.estimate) for r in running))
            bar.set_postfix_str(
                f"{len(plan.tasks) - len(queue) - len(running)}/{len(plan.tasks)} tasks, {len(failed)} failed, "
                f"running: {'; '.join(r.task.name for r in running)}"[:160]
            )
    return failed


_BAR = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} estimated s [{elapsed}<{remaining}] {postfix}"


def _ready(task: Task, untrained: set[str]) -> bool:
    return task.kind == "train" or task.model not in untrained


def _drop_dependents(queue: list[Task], failed_task: Task, log: Path, failed: list) -> list[Task]:
    """A model whose training failed cannot be evaluated: its evaluation task fails with it (the training's
    log says why)."""
    if failed_task.kind != "train":
        return queue
    dependents = [t for t in queue if t.model == failed_task.model]
    failed.extend((t, log) for t in dependents)
    return [t for t in queue if t.model != failed_task.model]
