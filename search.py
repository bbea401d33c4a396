"""Run (or continue) an Optuna search defined in sweeps/<name>.yaml; every trial is a tracked run.

python search.py cfg_sampling                       # 30 trials of CFG scale and sampling ranges, one training
python search.py cfg_sampling --workers 2           # two worker processes on the same study
python search.py kde_alpha                          # retrains per trial; bad trials pruned through Lightning
python search.py steps_pareto                       # multi-objective: PDMS versus denoising steps
python search.py cfg_sampling --storage postgresql://user@host/db   # many machines on one study
python search.py cfg_sampling --export-only          # the report of the study as it stands
python search.py cfg_sampling -- tracking.root=/shared/runs data.root=/shared/data   # overrides of every trial
optuna-dashboard sqlite:///outputs/runs/sweeps/cfg_sampling.db    # the study in a browser (the ui extra)

Re-running the command continues the study: finished trials are kept, the budget (`n_trials`) counts
them, and trials of killed workers are re-run with their parameters. The best parameters, the trials table
and Optuna's plots go to reports/sweeps/<name>/.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from flowr2a.data.pipeline import available_cores  # noqa: E402
from flowr2a.file_io import exclusive  # noqa: E402
from flowr2a.search.definition import SWEEPS, available, load_definition  # noqa: E402
from flowr2a.search.export import export_study  # noqa: E402
from flowr2a.search.objective import check_space, compose_trial, make_objective  # noqa: E402
from flowr2a.search.study import (  # noqa: E402
    budget_used,
    default_storage,
    fail_running,
    load_study,
    new_stream,
    open_storage,
    run_worker,
)  # fmt: skip


def arguments(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("name", help=f"a search of sweeps/: {', '.join(available())}")
    parser.add_argument("--workers", type=int, default=1, help="worker processes on this machine")
    parser.add_argument(
        "--trials", type=int, default=None, help="the study's total budget (default: n_trials)"
    )
    parser.add_argument(
        "--storage", default=None, help="an Optuna RDB URL (default: SQLite in the run store)"
    )
    parser.add_argument("--report-dir", default=None, help="default: reports/sweeps/<name>")
    parser.add_argument("--export-only", action="store_true")
    parser.add_argument("--fail-running", action="store_true",
                        help="first fail and re-queue every RUNNING trial (only while no worker runs)")  # fmt: skip
    parser.add_argument("--sweeps-dir", default=str(SWEEPS), help="where <name>.yaml is (default: sweeps/)")
    parser.add_argument("--sampler-stream", type=int, default=None,
                        help="seed the sampler with this stream (as a trial's `sampler_stream` records it) to "
                             "replay a process's draws; default: a new one per process")  # fmt: skip
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    args.overrides = argv[split + 1 :]  # Hydra overrides of every trial
    if args.workers < 1 or (args.trials is not None and args.trials < 1):
        parser.error(f"--workers={args.workers} and --trials={args.trials} must be >= 1")
    if args.sampler_stream is not None and args.sampler_stream < 0:
        parser.error(f"--sampler-stream={args.sampler_stream} must be >= 0")
    args.stream = new_stream() if args.sampler_stream is None else args.sampler_stream
    return args


def setup(args, worker_index: int = 0):
    """The definition, the storage URL and the study, checked before any trial runs (bad overrides fail
    here). Worker i samples stream + i."""
    definition = load_definition(args.name, Path(args.sweeps_dir))
    extra = list(args.overrides)
    root = Path(
        compose_trial([*definition.overrides, *extra]).tracking.root
    ).resolve()
    url = args.storage or default_storage(definition, root)
    # Two commands creating one storage at once race on its schema tables (SQLite: "UNIQUE constraint
    # failed: alembic_version"): create or open it under the study's lock.
    with exclusive(root / "sweeps" / f"{definition.name}.lock"):
        study = load_study(definition, open_storage(url, definition), args.stream + worker_index)
    return definition, extra, root, url, study


def worker(args, threads: int, index: int, ready=None) -> int:
    torch.set_num_threads(threads)
    definition, extra, root, _, study = setup(args, index)
    if ready is not None:
        ready.wait(
            timeout=600
        )  # all workers start their trials together, none races ahead while others import
    budget = args.trials or definition.n_trials
    lock = root / "sweeps" / f"{definition.name}.lock"
    objective = make_objective(definition, extra, args.stream + index)
    return run_worker(study, objective, budget, lock, definition.heartbeat_s / 2)


def main(argv=None) -> None:
    args = arguments(argv)
    definition, extra, _, url, study = setup(args)
    if not args.export_only:
        check_space(definition, extra)  # both ends of every range compose and pass the checks: no trial spent
    budget = args.trials or definition.n_trials
    if args.fail_running:
        print(f"failed and re-queued the running trials {fail_running(study, open_storage(url, definition))}")
    print(f"study {definition.name} in {url}: {budget_used(study)} of {budget} trials used; sampler stream "
          f"{args.stream} (--sampler-stream {args.stream} replays these draws)")  # fmt: skip
    if not args.export_only:
        threads = max(1, available_cores() // args.workers)
        if args.workers > 1 and not study.get_trials(deepcopy=False):
            args_first = argparse.Namespace(**{**vars(args), "trials": 1})
            # The first trial alone, on every core: a model the others reuse is trained once.
            worker(args_first, available_cores(), args.workers)  # a stream of its own: no worker replays it
        context = multiprocessing.get_context("spawn")
        ready = context.Barrier(args.workers) if args.workers > 1 else None
        others = [
            context.Process(target=worker, args=(args, threads, i, ready)) for i in range(1, args.workers)
        ]
        for process in others:
            process.start()
        worker(args, threads, 0, ready)
        for process in others:
            process.join()
        if any(p.exitcode for p in others):
            raise SystemExit(f"a worker failed: exit codes {[p.exitcode for p in others]}")
    out_dir = Path(args.report_dir) if args.report_dir else ROOT / "reports" / "sweeps" / definition.name
    summary = export_study(load_study(definition, open_storage(url, definition)), definition, out_dir)
    print(f"{summary['trials']} -> {out_dir}; best: {summary['best'][:3]}")
    print(f"browse: optuna-dashboard {url}   (pip install -e \".[ui]\"); the trials' runs: python runs.py mlflow")


if __name__ == "__main__":
    try:
        main()
    except ValueError as error:  # a bad definition, space or storage: the message names it, no traceback
        raise SystemExit(f"search.py: {error}") from None
