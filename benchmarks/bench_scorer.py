"""Scorer benchmark: batched vs reference on the same scenes, one core, in one run.

Prints, per scene type: trajectories/s of the batched scorer for one scene x N trajectories (cold: first
call on the scene, building its map index and scoring the human; warm: later calls), the reference
scorer's trajectories/s on a subset of the same trajectories, their ratio, and the batched call's peak
traced memory. Targets (issue 2): one scene x 8192 in <= 1 s on one core; >= 100x the reference.

    python benchmarks/bench_scorer.py [--trajectories 8192] [--reference-subset 48] [--repeats 3]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core: set before numpy loads its BLAS

import argparse
import statistics
import time
import tracemalloc

from flowr2a.sim import scorer as batched
from flowr2a.sim.motion_primitives import motion_primitives
from flowr2a.sim.reference import score_reference
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log

SCENE_TYPES = ("straight", "curve", "intersection_4way", "intersection_t")


def pick_scenes(seed: int) -> dict:
    found, log_index = {}, 0
    while len(found) < len(SCENE_TYPES) and log_index < 200:
        scene = generate_log(WorldConfig(), seed, "bench", log_index)[0]
        found.setdefault(scene.scene_type, scene)
        log_index += 1
    return found


def time_call(fn, *args):
    start = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - start, out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--trajectories", type=int, default=8192)
    parser.add_argument("--reference-subset", type=int, default=48)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"one core, {args.trajectories} trajectories per scene, reference on {args.reference_subset}")
    header = f"{'scene':<18} {'cold s':>7} {'warm s':>7} {'batched traj/s':>15} {'reference traj/s':>17} {'ratio':>7} {'peak MiB':>9}"
    print(header)
    print("-" * len(header))
    for name, scene in pick_scenes(args.seed).items():
        trajectories = motion_primitives(float(scene.ego_state[3]), args.trajectories, args.seed)
        batched.clear_cache()
        cold, _ = time_call(batched.score, scene, trajectories)
        warm = statistics.median(
            time_call(batched.score, scene, trajectories)[0] for _ in range(args.repeats)
        )
        tracemalloc.start()
        batched.score(scene, trajectories)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        subset = trajectories[:: max(1, args.trajectories // args.reference_subset)][: args.reference_subset]
        ref_time, _ = time_call(score_reference, scene, subset)
        batched_rate = args.trajectories / warm
        reference_rate = len(subset) / ref_time
        print(
            f"{name:<18} {cold:7.2f} {warm:7.2f} {batched_rate:15.0f} {reference_rate:17.1f} "
            f"{batched_rate / reference_rate:7.0f} {peak:9.0f}"
        )


if __name__ == "__main__":
    main()
