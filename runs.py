"""The run store from the command line: list its runs, or mirror them into MLflow to browse and compare.

python runs.py list                                  # every run: status, grid, cell, seed, model, PDMS
python runs.py list --grid table4 --status failed    # only those
python runs.py mlflow                                # every record -> sqlite:///outputs/runs/mlflow/mlflow.db
python runs.py mlflow --root /shared/runs --uri http://tracking-host:5000
mlflow ui --backend-store-uri sqlite:///outputs/runs/mlflow/mlflow.db      # then open http://127.0.0.1:5000
optuna-dashboard sqlite:///outputs/runs/sweeps/cfg_sampling.db             # a search's study

The export is idempotent (a second one updates what changed and duplicates nothing); `mlflow` and
`optuna-dashboard` come with the UI extra: pip install -e ".[ui]".
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from flowr2a.tracking.run_store import CorruptRecordError, RunStore  # noqa: E402

COLUMNS = [
    "run_id",
    "status",
    "grid",
    "cell",
    "planner",
    "seed",
    "training.status",
    "metrics.selected@all/pdms",
]


def arguments(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("command", choices=["list", "mlflow"])
    parser.add_argument("--root", default="outputs/runs", help="the run store (tracking.root)")
    parser.add_argument("--grid", default=None, help="only the runs of this grid (a search: search_<name>)")
    parser.add_argument("--status", default=None, choices=["running", "done", "failed", "pruned"])
    parser.add_argument("--uri", default=None, help="MLflow tracking URI (default: SQLite in the run store)")
    return parser.parse_args(argv)


def selected(args) -> RunStore:
    """The store with only the records asked for; a missing root, an unreadable record or an empty
    selection stops here."""
    root = Path(args.root)
    if not root.is_dir():
        raise SystemExit(f"--root {root} is not a folder (the run store is tracking.root, e.g. outputs/runs)")
    try:
        store = RunStore(root)
    except CorruptRecordError as error:
        raise SystemExit(str(error)) from None
    everything = store.records
    store.records = [
        r for r in everything
        if (args.grid is None or r.get("grid") == args.grid) and (args.status is None or r["status"] == args.status)
    ]  # fmt: skip
    if not store.records:
        grids = sorted({str(r.get("grid")) for r in everything})
        raise SystemExit(
            f"no run under {root} with grid={args.grid} status={args.status} ({len(everything)} runs; grids: {grids})"
        )
    return store


def export_mlflow(args, records: list[dict]) -> None:
    if importlib.util.find_spec("mlflow") is None:
        raise SystemExit('runs.py mlflow needs MLflow: pip install -e ".[ui]"')
    from flowr2a.tracking.mlflow_mirror import default_uri, export_records, open_client

    root = Path(args.root).resolve()
    uri = args.uri or default_uri(root)
    counts, failures = export_records(records, open_client(uri), uri)
    print(f"{len(records)} runs -> {uri}: " + ", ".join(f"{n} {what}" for what, n in sorted(counts.items())))
    print(f"browse: mlflow ui --backend-store-uri {uri}")
    for study in sorted((root / "sweeps").glob("*.db")):
        print(f"search {study.stem}: optuna-dashboard sqlite:///{study}")
    if failures:  # the others are exported: say which were not, and fail the command
        raise SystemExit(f"{len(failures)} runs not exported:\n" + "\n".join(failures))


def main(argv=None) -> None:
    args = arguments(argv)
    store = selected(args)
    if args.command == "list":
        print(store.frame().reindex(columns=COLUMNS).to_string(index=False))
    else:
        export_mlflow(args, store.records)


if __name__ == "__main__":
    main()
