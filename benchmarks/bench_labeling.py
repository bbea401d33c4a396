"""Labeling throughput: scenes/s of the dense labeling (world generation, batched scoring of the whole
vocabulary and the human, KDE density, inputs and targets, encoding) at V = 1024 and V = 8192, on one
core, with the reference scorer's time for the same vocabulary measured on a subset side by side.

The reference scorer works trajectory by trajectory, so its time per scene is its measured time per
trajectory times V (linear by construction); the batched figure is measured on whole scenes.

    python benchmarks/bench_labeling.py [--logs 2] [--sizes 1024 8192] [--reference-subset 24]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core: set before numpy loads its BLAS

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from flowr2a.data.config import DataConfig
from flowr2a.data.density import score_density
from flowr2a.data.features import FeatureConfig, build_features
from flowr2a.data.label_schema import encode
from flowr2a.data.labeling import LabelJob
from flowr2a.data.pipeline import field_specs
from flowr2a.data.store_files import write_npz
from flowr2a.data.vocabulary import VocabConfig, build_vocabulary
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference import score_reference
from flowr2a.sim.scorer import clear_cache, score
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log


def timed(fn, *args):
    start = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - start, out


def label_breakdown(job: LabelJob, vocab: np.ndarray, logs: int) -> dict[str, float]:
    """Seconds per scene of each labeling stage, over `logs` logs (cold scorer caches, as in labeling)."""
    totals = dict.fromkeys(("world", "vocabulary", "human", "density", "features", "encode"), 0.0)
    scenes_done = 0
    for log in range(logs):
        seconds, scenes = timed(generate_log, job.world, job.data.seed, "bench", log)
        totals["world"] += seconds
        for scene in scenes:
            clear_cache()
            seconds, result = timed(score, scene, vocab, job.label_scorer)
            totals["vocabulary"] += seconds
            totals["human"] += timed(score, scene, scene.human_poses[None], job.label_scorer)[0]
            totals["density"] += timed(
                score_density, getattr(result, job.data.density.metric), job.data.density
            )[0]
            totals["features"] += timed(build_features, scene, job.features)[0]
            totals["encode"] += timed(encode, result, True)[0]
            scenes_done += 1
    return {k: v / scenes_done for k, v in totals.items()}


def stored_bytes_per_scene(job: LabelJob, size: int) -> tuple[int, int]:
    """(labels, inputs + targets + identifiers) bytes per scene in the memory-mapped field files."""
    specs = field_specs(job, size)
    nbytes = {name: int(np.prod(shape)) * dtype.itemsize for name, (shape, dtype) in specs.items()}
    labels = sum(v for k, v in nbytes.items() if k.startswith(("vocab.", "human.")))
    return labels, sum(nbytes.values()) - labels


def scene_archive_bytes(job: LabelJob, logs: int) -> float:
    """Mean compressed bytes of a stored Scene (scenes.npz), over `logs` logs."""
    with tempfile.TemporaryDirectory() as tmp:
        sizes = []
        for log in range(logs):
            for scene in generate_log(job.world, job.data.seed, "bench", log):
                write_npz(Path(tmp) / "s.npz", scene.to_arrays(), compress=True)
                sizes.append((Path(tmp) / "s.npz").stat().st_size)
    return float(np.mean(sizes))


def reference_seconds_per_trajectory(job: LabelJob, vocab: np.ndarray, subset: int) -> float:
    scene = generate_log(job.world, job.data.seed, "bench", 0)[0]
    picks = np.linspace(0, len(vocab) - 1, subset).astype(int)
    seconds, _ = timed(score_reference, scene, vocab[picks], job.label_scorer)
    return seconds / subset


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--logs", type=int, default=2, help="logs per size (4 scenes each)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 8192])
    parser.add_argument("--reference-subset", type=int, default=24)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    job = LabelJob(WorldConfig(), ScorerConfig(), FeatureConfig(), DataConfig())
    print(f"one core; {args.logs} logs x {job.world.log.frames_per_log} frames per size")
    print(
        f"stored Scene (scenes.npz, compressed): {scene_archive_bytes(job, args.logs) / 1024:.0f} KiB per scene"
    )
    columns = (
        "V",
        "labels KiB",
        "features KiB",
        "vocab build s",
        "s/scene",
        "scenes/s",
        "reference s/scene",
        "ratio",
    )
    print(" ".join(f"{c:>{max(len(c), 6)}}" for c in columns) + "  breakdown s/scene")
    for size in args.sizes:
        vocab_cfg = dataclasses.replace(VocabConfig(), size=size)
        build_seconds, vocab = timed(build_vocabulary, job.world, vocab_cfg)
        stages = label_breakdown(job, vocab, args.logs)
        per_scene = sum(stages.values())
        reference = reference_seconds_per_trajectory(job, vocab, args.reference_subset) * size
        reference += per_scene - stages["vocabulary"]  # the same world, features and encoding around it
        breakdown = " ".join(f"{k}={v:.3f}" for k, v in stages.items())
        labels, features = stored_bytes_per_scene(job, size)
        row = (size, labels / 1024, features / 1024, build_seconds, per_scene, 1 / per_scene, reference)
        cells = [f"{v:>{max(len(c), 6)}.{0 if c == 'V' else 2}f}" for c, v in zip(columns, row)]
        print(" ".join(cells) + f" {reference / per_scene:>6.0f}  {breakdown}")


if __name__ == "__main__":
    main()
