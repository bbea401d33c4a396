"""Loader throughput: batches/s of the dense-reward DataLoader (memory-mapped store, inverse-density draws
for the decoder and the selector, decoded labels) for a batch size, in-process and with worker processes.

It labels a small store in a temporary folder first (or reuses `--root`). The target is 10x the batches/s
that a training step consumes; `bench_training.py` prints the two side by side.

    python benchmarks/bench_loader.py [--batch-size 32] [--logs 8] [--vocab-size 1024] [--workers 0 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time

from flowr2a.data.config import DataConfig, PairDrawsConfig, ShardSpec, SplitConfig
from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.data.features import FeatureConfig
from flowr2a.data.labeling import LabelJob
from flowr2a.data.pipeline import available_cores, label_shard, open_store_split
from flowr2a.data.vocabulary import VocabConfig
from flowr2a.sim.config import ScorerConfig
from flowr2a.world.config import WorldConfig


def batches_per_second(dataset: DenseRewardDataset, batch_size: int, workers: int, seconds: float) -> float:
    loader = dataset.loader(batch_size, shuffle=True, num_workers=workers, persistent_workers=workers > 0)
    batches, start = 0, None
    while start is None or time.perf_counter() - start < seconds:
        for _ in loader:
            if start is None:  # the first batch pays for worker start-up
                start = time.perf_counter()
                continue
            batches += 1
            if time.perf_counter() - start >= seconds:
                break
    return batches / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--logs", type=int, default=8)
    parser.add_argument("--vocab-size", type=int, default=1024)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--root", default=None, help="store root (default: a temporary folder)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_loader_") as scratch:
        run(args, args.root or scratch)


def run(args: argparse.Namespace, root: str) -> None:
    data = DataConfig(root=root, train=SplitConfig(args.logs), verify_checksums=False)
    job = LabelJob(WorldConfig(), ScorerConfig(), FeatureConfig(), data, test_logs=1)  # train alone is read
    vocab_cfg = dataclasses.replace(VocabConfig(), size=args.vocab_size)
    label_shard(job, vocab_cfg, "train", ShardSpec(0, 1), num_workers=available_cores())
    split, vocab = open_store_split(job, vocab_cfg, "train")
    dataset = DenseRewardDataset(split, vocab, PairDrawsConfig())
    print(f"{len(split)} scenes, V = {len(vocab)}, batch {args.batch_size}, store {root}")
    for workers in args.workers:
        rate = batches_per_second(dataset, args.batch_size, workers, args.seconds)
        print(f"workers={workers}: {rate:8.1f} batches/s  {rate * args.batch_size:9.0f} scenes/s")


if __name__ == "__main__":
    main()
