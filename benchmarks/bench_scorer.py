"""Scorer benchmark: milliseconds to score P trajectories in a scene the process has not scored before (every
v1/v2 sub-score, both per-timestep arrays, the human filter), one core, over several generated scenes; with
--baseline, the same measurement in an earlier checkout side by side, and the ratio. --reference-subset adds
the reference scorer's trajectories/s on a subset of the same trajectories (the oracle's speed).

P = 92 is what stage 2 and an N = 60 evaluation score per scene (60 proposals around the human's plan and
32 vocabulary-like motion primitives); P = 1025 a labeling call (the vocabulary plus the human); P = 8192 the
paper-size vocabulary. Target (issue 13): <= 20 ms per unseen scene at P = 92.

    python benchmarks/bench_scorer.py [--trajectories 92 1025 8192] [--scenes 12] [--baseline ../base]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core: set before numpy loads its BLAS

import argparse
import json
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from side_by_side import check_baseline, load_average, ratio, run_in


def trajectory_set(scene, count: int, seed: int) -> np.ndarray:
    """`count` ego-frame (P, 8, 3) plans: up to 60 perturbations of the human's, then motion primitives."""
    from flowr2a.sim.motion_primitives import motion_primitives

    rng = np.random.default_rng(seed)
    near = min(60, count)
    human = scene.human_poses  # (8, 3)
    perturbed = (
        human[None]
        + rng.normal(0.0, 1.0, (near, 8, 3))
        * np.array([1.0, 0.4, 0.02])
        * np.linspace(0.2, 1.0, 8)[None, :, None]
    )
    if count == near:
        return perturbed
    primitives = motion_primitives(float(scene.ego_state[3]), count - near, seed)[:, 4::5]  # (P, 8, 3)
    return np.concatenate([perturbed, primitives])


def measure(args: dict) -> dict:
    """ms per unseen scene for each P (median over scenes, best of `repeats` passes), peak traced MiB."""
    from flowr2a.sim import scorer
    from flowr2a.world.config import WorldConfig

    try:
        from flowr2a.sim.reference_planner import planned_log
    except ImportError:  # a baseline tree from before issue 14: its generate_log plans the reference itself
        from flowr2a.world.generator import generate_log as planned_log

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    scenes = [planned_log(WorldConfig(), args["seed"], "bench", i)[0] for i in range(args["scenes"])]
    forget = getattr(scorer, "clear_cache", lambda: None)  # trees with a per-scene cache: a first call
    out = {}
    for count in args["trajectories"]:
        sets = [trajectory_set(s, count, i) for i, s in enumerate(scenes)]
        forget()
        scorer.score(scenes[0], sets[0])  # imports, caches of constant matrices
        passes = []
        for _ in range(args["repeats"]):
            times = []
            for scene, trajectories in zip(scenes, sets):
                forget()
                start = time.perf_counter()
                scorer.score(scene, trajectories)
                times.append(time.perf_counter() - start)
            passes.append(statistics.median(times))
        forget()
        tracemalloc.start()
        scorer.score(scenes[0], sets[0])
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        out[str(count)] = {"ms": 1000 * min(passes), "peak_mib": peak}
    if args.get("reference_subset"):
        from flowr2a.sim.reference import score_reference

        subset = sets[0][: args["reference_subset"]]
        start = time.perf_counter()
        score_reference(scenes[0], subset)
        out["reference_traj_per_s"] = len(subset) / (time.perf_counter() - start)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--trajectories", type=int, nargs="+", default=[92, 1025, 8192])
    parser.add_argument("--scenes", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference-subset", type=int, default=0)
    parser.add_argument("--baseline", default=None, help="a checkout of an earlier commit to compare with")
    parser.add_argument("--measure", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(json.loads(args.measure))))
        return
    baseline = check_baseline(args.baseline)
    settings = {
        k: getattr(args, k) for k in ("trajectories", "scenes", "repeats", "seed", "reference_subset")
    }
    print(f"one core; {args.scenes} generated scenes, each scored as a first call; {load_average()}")
    here = Path(__file__).resolve().parents[1]
    current = run_in(here, Path(__file__).resolve(), settings)
    before = run_in(baseline, Path(__file__).resolve(), settings) if baseline else None
    print(
        f"{'P':>6} {'ms/scene':>9} {'peak MiB':>9}"
        + (f" {'baseline ms':>12} {'peak MiB':>9} {'speed-up':>9}" if before else "")
    )
    for count in args.trajectories:
        row = current[str(count)]
        line = f"{count:>6} {row['ms']:9.1f} {row['peak_mib']:9.0f}"
        if before:
            old = before[str(count)]
            line += f" {old['ms']:12.1f} {old['peak_mib']:9.0f} {ratio(old['ms'], row['ms']):>9}"
        print(line)
    if args.reference_subset:
        largest = current[str(max(args.trajectories))]
        rate = max(args.trajectories) / (largest["ms"] / 1000)
        print(
            f"reference scorer: {current['reference_traj_per_s']:.1f} trajectories/s; batched at "
            f"P = {max(args.trajectories)}: {rate:.0f} trajectories/s ({rate / current['reference_traj_per_s']:.0f}x)"
        )
    print(load_average())


if __name__ == "__main__":
    main()
