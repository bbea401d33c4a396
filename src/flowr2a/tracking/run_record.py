"""The record of one run, `<run dir>/run.json`: what ran (resolved config, command-line overrides, training
and run fingerprints, git revision and dirty flag, seed, library versions), when (start, end), how it went
(`running` -> `done` | `failed` with the traceback | `pruned` by a search), how its model came about
(trained here, resumed from another run's checkpoint, or reused from a run with the same training
fingerprint) and its final metrics. Lightning's CSV logs sit beside it in `logs/`.

The file is created whole by a hard link that fails if the name exists (a second run can never take over a
folder, and a reader never sees half a record), and every update rewrites it atomically, so a crash leaves
the previous complete version.
"""

from __future__ import annotations

import datetime as dt
import io
import json
import os
import socket
import sys
import threading
import traceback
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from flowr2a.file_io import write_atomically
from flowr2a.tracking.environment import git_state, library_versions

RECORD_NAME = "run.json"
SCENE_METRICS = "scene_metrics.npz"  # per-scene evaluation metrics beside run.json
STATUSES = ("running", "done", "failed", "pruned")
REPO = Path(__file__).resolve().parents[3]


def utc_now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="microseconds")


HEARTBEAT_S = 60.0  # a running record's `heartbeat` is refreshed this often ...
STALE_S = 5 * HEARTBEAT_S  # ... and a run whose heartbeat is older than this is dead (any host)


class RunRecord:
    def __init__(self, path: Path, data: dict):
        self.path, self.data = path, data
        self._lock = threading.Lock()  # the heartbeat thread and the run both rewrite the record
        self._beating = threading.Event()

    @classmethod
    def create(cls, run_dir: Path, cfg: DictConfig, overrides: list[str], fingerprints: dict) -> RunRecord:
        """A new `running` record; refuses a folder that already holds one."""
        run_dir.mkdir(parents=True, exist_ok=True)
        data = {
            "run_id": run_dir.name,
            "status": "running",
            "started": utc_now(),
            "ended": None,
            "grid": cfg.tracking.grid,
            "cell": cfg.tracking.cell,
            "planner": cfg.model.get("kind", "flowr2a"),
            "seed": int(cfg.seed),
            **fingerprints,  # training_fingerprint, run_fingerprint
            "overrides": list(overrides),
            "command": sys.argv,
            "cwd": os.getcwd(),  # where the command's relative paths resolve (committed evidence strips it)
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "git": git_state(REPO),
            "libraries": library_versions(),
            "training": None,
            "metrics": None,
            "error": None,
            "config": OmegaConf.to_container(cfg, resolve=True),
        }
        path = run_dir / RECORD_NAME
        staged = run_dir / f".{RECORD_NAME}.new{os.getpid()}"
        staged.write_text(json.dumps(data, indent=2))
        try:  # a hard link appears whole or not at all, and fails if any run wrote here first
            os.link(staged, path)
        finally:
            staged.unlink()
        return cls(path, data)

    def update(self, **fields) -> None:
        with self._lock:
            self.data.update(fields)
            text = json.dumps(self.data, indent=2).encode()
            write_atomically(self.path, lambda f: f.write(text))

    def start_heartbeat(self, interval_s: float = HEARTBEAT_S) -> None:
        """Refresh `heartbeat` every `interval_s` while the run lives (a daemon thread: it dies with the
        process, which is the point), so that a reader elsewhere can tell a killed run (`is_dead`)."""
        self.update(heartbeat=utc_now())

        def beat():
            while not self._beating.wait(interval_s):
                if self.data.get("status") != "running":
                    return
                self.update(heartbeat=utc_now())

        threading.Thread(target=beat, name=f"heartbeat {self.path.parent.name}", daemon=True).start()

    def stop_heartbeat(self) -> None:
        self._beating.set()

    def finish(self, metrics: dict[str, float], scene_metrics: dict[str, np.ndarray] | None = None) -> None:
        """`done` with the metrics; `scene_metrics` (per-scene columns) go to SCENE_METRICS beside the
        record first, so that a done record always has its per-scene file."""
        if scene_metrics:
            buffer = io.BytesIO()
            np.savez_compressed(buffer, **scene_metrics)
            write_atomically(self.path.parent / SCENE_METRICS, lambda f: f.write(buffer.getvalue()))
            self.data["scene_metrics"] = SCENE_METRICS
        self.stop_heartbeat()
        self.update(status="done", ended=utc_now(), metrics=metrics)

    def fail(self, error: BaseException, status: str = "failed") -> None:
        self.stop_heartbeat()
        text = "".join(traceback.format_exception(type(error), error, error.__traceback__))
        self.update(
            status=status,
            ended=utc_now(),
            error={"type": type(error).__name__, "message": str(error), "traceback": text},
        )


def is_dead(record: dict, now: dt.datetime | None = None) -> str | None:
    """Why a `running` record's process is gone, or None while it may live: its pid is not running on this
    host, or its heartbeat stopped more than STALE_S ago (a record without one: the pid test only)."""
    if record.get("status") != "running":
        return None
    if (
        record.get("host") == socket.gethostname()
        and record.get("pid")
        and not _pid_alive(int(record["pid"]))
    ):
        return f"its process {record['pid']} on {record['host']} is not running"
    beat = record.get("heartbeat")
    if beat:
        age = ((now or dt.datetime.now(dt.timezone.utc)) - dt.datetime.fromisoformat(beat)).total_seconds()
        if age > STALE_S:
            return f"its heartbeat stopped {age:.0f} s ago (at {beat}, on {record.get('host')})"
    return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True
