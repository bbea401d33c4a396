"""Seconds per evaluation point: a trained FlowR2A checkpoint evaluated on the test split (perception,
proposals, the selector, every proposal and the anchor simulated by our scorer; no latency sampling), at
N = 1 (the single-proposal grids) and N = 60 (the default), on every core; then a grid of inference-only
points evaluated together (this tree: one pass, `evaluate_points`) against one evaluation per point. With
--baseline, the single points in an earlier checkout side by side (its one-point-at-a-time API).

The checkpoint and its store come from a finished run: --overrides are the run's data overrides (the store
must be labeled in both trees' format). Target (issue 13): <= 10 s per point at N = 60 on 200 scenes.

    python benchmarks/bench_evaluation.py --checkpoint outputs/runs/<run>/checkpoints/last.ckpt \
        [--baseline ../base] [--overrides data.root=data] [--grid-scales 1 3 5 7]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from side_by_side import check_baseline, load_average, ratio, run_in


def load(args: dict):
    """(model, test dataset, sampling, evaluation config, scorer, scene pool) in whichever tree runs this."""
    import torch
    from hydra import compose, initialize_config_dir

    try:
        from flowr2a.app.build import build_data
    except ImportError:  # trees before the orchestration moved into the package
        sys.path.insert(0, str(Path.cwd()))
        from train import build_data
    from flowr2a.training.flowr2a_module import FlowR2AModule

    with initialize_config_dir(str(Path.cwd() / "conf"), version_base=None):
        cfg = compose("config", overrides=[*args["overrides"], "evaluation.latency_scenes=0"])
    job, data, sampling, evaluation = build_data(cfg)
    data.setup("test")
    model = FlowR2AModule.load_from_checkpoint(args["checkpoint"], map_location="cpu").model.eval()
    torch.set_num_threads(args["threads"])
    return model, data.datasets["test"], sampling, evaluation, job.sim, data.scene_pool


def measure(args: dict) -> dict:
    from flowr2a.evaluation import evaluate as evaluation_module

    model, dataset, sampling, evaluation, scorer, pool = load(args)
    out = {"scenes": len(dataset), "grid_proposals": args["grid_proposals"]}
    for n in args["proposals"]:
        point = dataclasses.replace(sampling, num_proposals=n)
        start = time.perf_counter()
        metrics = evaluation_module.evaluate_planner(model, dataset, point, evaluation, scorer, 0, pool)
        out[f"N={n}"] = {"seconds": time.perf_counter() - start, "pdms": metrics["selected@all/pdms"]}
    grid = [
        dataclasses.replace(sampling, cfg_scale=float(w), num_proposals=args["grid_proposals"])
        for w in args["grid_scales"]
    ]
    start = time.perf_counter()
    for point in grid:
        evaluation_module.evaluate_planner(model, dataset, point, evaluation, scorer, 0, pool)
    out["grid_one_by_one"] = time.perf_counter() - start
    if hasattr(evaluation_module, "evaluate_points"):
        points = [evaluation_module.EvaluationPoint(p, evaluation) for p in grid]
        start = time.perf_counter()
        evaluation_module.evaluate_points(model, dataset, points, scorer, 0, pool)
        out["grid_one_pass"] = time.perf_counter() - start
    pool.close()
    out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoint", required=False)
    parser.add_argument("--overrides", nargs="*", default=[])
    parser.add_argument("--proposals", type=int, nargs="+", default=[1, 60])
    parser.add_argument("--grid-scales", type=float, nargs="+", default=[1.0, 3.0, 5.0, 7.0])
    parser.add_argument(
        "--grid-proposals", type=int, default=1, help="N of the grid's points (the cfg grid: 1)"
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--baseline", default=None)
    parser.add_argument("--measure", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(json.loads(args.measure))))
        return
    if not args.checkpoint or not Path(args.checkpoint).is_file():
        raise SystemExit(f"--checkpoint {args.checkpoint!r}: a FlowR2A checkpoint file is required")
    baseline = check_baseline(args.baseline)
    settings = {
        "checkpoint": str(Path(args.checkpoint).resolve()),
        "overrides": args.overrides,
        "proposals": args.proposals,
        "grid_scales": args.grid_scales,
        "grid_proposals": args.grid_proposals,
        "threads": args.threads,
    }
    print(f"evaluation of {args.checkpoint} with {args.threads} torch threads; {load_average()}")
    here = Path(__file__).resolve().parents[1]
    current = run_in(here, Path(__file__).resolve(), settings)
    before = run_in(baseline, Path(__file__).resolve(), settings) if baseline else None
    print(f"{current['scenes']} test scenes")
    for n in args.proposals:
        row = current[f"N={n}"]
        line = f"N = {n:>3}: {row['seconds']:6.1f} s per point (PDMS {row['pdms']:.3f})"
        if before:
            old = before[f"N={n}"]
            line += f"; baseline {old['seconds']:6.1f} s (PDMS {old['pdms']:.3f}), {ratio(old['seconds'], row['seconds'])}"
        print(line)
    k = len(args.grid_scales)
    line = f"grid of {k} CFG scales (N = {current['grid_proposals']}): one by one {current['grid_one_by_one']:.1f} s"
    if "grid_one_pass" in current:
        line += (
            f", one pass {current['grid_one_pass']:.1f} s ({current['grid_one_pass'] / k:.1f} s per point)"
        )
    if before:
        line += f"; baseline one by one {before['grid_one_by_one']:.1f} s"
    print(line)
    print(
        f"peak RSS {current['peak_mib']:.0f} MiB"
        + (f" (baseline {before['peak_mib']:.0f} MiB)" if before else "")
    )
    print(load_average())


if __name__ == "__main__":
    main()
