"""Training throughput of FlowR2A through Lightning: scenes/s per stage, the share of each step spent waiting
for data, and the loader's own batches/s beside the steps/s it feeds (issue 3's target: >= 10x).

Stage 1 is the joint step (perception, flow loss, selector on vocabulary draws); stage 2 adds the proposals
(N x K decoder passes under CFG, no grad) and their online labels (our scorer, one call per scene).
Data wait = time from one step's end to the next step's start (Lightning fetching the batch); step = time
from a step's start to its end (forward, backward, optimiser).

    python benchmarks/bench_training.py [--batches 20] [--workers 0 2] [hydra overrides ...]
    python benchmarks/bench_training.py data.train.num_logs=8 model=paper   # any train.py override

It uses the store the configuration addresses (labeling it first if missing).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import lightning as L
import torch
from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from flowr2a.app.build import build

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_loader import batches_per_second


class StepTimer(L.Callback):
    """Per stage, the seconds of each step and of each wait for its batch (the first step is warm-up)."""

    def __init__(self):
        self.steps: dict[int, list[float]] = {1: [], 2: []}
        self.waits: dict[int, list[float]] = {1: [], 2: []}
        self._end = self._start = None

    def on_train_epoch_start(self, trainer, module):
        self._end = None  # the loader's start-up is not a per-step wait

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        self._start = time.perf_counter()
        if self._end is not None:
            self.waits[module.stage].append(self._start - self._end)

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        self._end = time.perf_counter()
        if batch_idx > 0:
            self.steps[module.stage].append(self._end - self._start)


def measure(overrides: list[str], batches: int, workers: int) -> tuple[StepTimer, object, int]:
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        cfg = compose("config", overrides=[*overrides, f"num_workers={workers}",
                                           "stages.stage1_epochs=1", "stages.stage2_epochs=1"])  # fmt: skip
    _, module, data, _, _ = build(cfg)
    timer = StepTimer()
    trainer = L.Trainer(
        **{k: v for k, v in cfg.trainer.items() if k != "log_every_n_steps"},
        max_epochs=2,
        limit_train_batches=batches,
        limit_val_batches=0,
        reload_dataloaders_every_n_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        callbacks=[timer],
    )
    trainer.fit(module, datamodule=data)
    return timer, data, int(cfg.batch_size)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--batches", type=int, default=20, help="training steps timed per stage")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--loader-seconds", type=float, default=5.0)
    args, overrides = parser.parse_known_args()
    print(f"torch threads {torch.get_num_threads()}, overrides {overrides}")
    print(
        "| workers | stage | scenes/s | step ms | data wait ms | wait share | loader batches/s | loader / steps |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for workers in args.workers:
        timer, data, batch_size = measure(overrides, args.batches, workers)
        loader_rate = batches_per_second(data.datasets["train"], batch_size, workers, args.loader_seconds)
        for stage in (1, 2):
            step = sum(timer.steps[stage]) / len(timer.steps[stage])
            wait = sum(timer.waits[stage]) / len(timer.waits[stage])
            print(
                f"| {workers} | {stage} | {batch_size / (step + wait):.1f} | {1e3 * step:.0f} | {1e3 * wait:.1f} "
                f"| {wait / (step + wait):.1%} | {loader_rate:.1f} | {loader_rate * (step + wait):.0f}x |"
            )


if __name__ == "__main__":
    main()
