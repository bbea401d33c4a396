"""Cost of an inference-only Optuna search: runs (or continues) `search.py <name>` and prints, from the run
records of its trials, how many trainings it took and their time, each trial's evaluation time, the wall
time, and what as many trainings as trials would have cost, side by side.

    python benchmarks/bench_search.py cfg_sampling [--trials 30] [-- tracking.root=... data.root=...]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import search
from flowr2a.search.objective import compose_trial
from flowr2a.tracking.run_store import RunStore


def summary(name: str, root: Path) -> dict:
    """Trainings and evaluation seconds of the search's trial runs (a reused model counts its source once)."""
    store = RunStore(root)
    by_id = {r["run_id"]: r for r in store.records}
    trials = [r for r in store.records if r["grid"] == f"search_{name}" and r["status"] == "done"]
    sources = {}
    for record in trials:
        training = record["training"]
        source = by_id.get(training.get("from_run")) if training["status"] == "reused" else record
        if source is not None and (source.get("training") or {}).get("done"):
            sources[source["run_id"]] = source["training"]["seconds"]
    return {
        "trials": len(trials),
        "trained_in_search": sum(r["training"]["status"] != "reused" for r in trials),
        "trainings": len(sources),
        "training_s": sum(sources.values()),
        "evaluation_s": [r["evaluation_seconds"] for r in trials],
    }


def main() -> None:
    args = search.arguments()
    start = time.perf_counter()
    search.main(sys.argv[1:])
    wall = time.perf_counter() - start
    definition = search.load_definition(args.name, Path(args.sweeps_dir))
    root = Path(compose_trial([*definition.overrides, *args.overrides]).tracking.root).resolve()
    s = summary(args.name, root)
    evaluation = s["evaluation_s"]
    print(f"search {args.name}: {s['trials']} finished trials, wall time of this call {wall:.0f} s")
    print(f"  trainings behind them: {s['trainings']} ({s['trained_in_search']} done inside the search), "
          f"{s['training_s']:.0f} s of training")  # fmt: skip
    if evaluation:
        print(
            f"  evaluation per trial: median {statistics.median(evaluation):.1f} s, total {sum(evaluation):.0f} s"
        )
        per_training = s["training_s"] / max(1, s["trainings"])
        reused = s["training_s"] + sum(evaluation)
        retrained = s["trials"] * per_training + sum(evaluation)
        print(f"  one training + {s['trials']} evaluations: {reused:.0f} s; {s['trials']} trainings + "
              f"evaluations would be {retrained:.0f} s ({retrained / reused:.1f}x)")  # fmt: skip


if __name__ == "__main__":
    main()
