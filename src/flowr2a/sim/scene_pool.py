"""Per-scene scorer work in worker processes: scoring is numpy on one core per call, so while the training
or evaluation process waits for labels, the other cores score the rest of the batch's scenes."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor


class ScenePool:
    """`map(fn, ...)` over scenes; in-process for one worker, else in a pool started on first use.

    `fn` must be a module-level function (workers are spawned: no fork of a parent holding torch threads).
    """

    def __init__(self, workers: int):
        if workers < 1:
            raise ValueError(f"workers={workers} must be >= 1")
        self.workers = workers
        self._executor: ProcessPoolExecutor | None = None

    def map(self, fn: Callable, *iterables: Iterable) -> list:
        if self.workers == 1:
            return list(map(fn, *iterables))
        if self._executor is None:
            self._executor = ProcessPoolExecutor(
                self.workers, mp_context=multiprocessing.get_context("spawn")
            )
        return list(self._executor.map(fn, *iterables))

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None

    def __getstate__(self):  # a pool does not travel to DataLoader workers or into checkpoints
        return {"workers": self.workers, "_executor": None}
