"""Run a whole study — every grid a report needs — and regenerate the report, in one command.

python study.py paper                       # the paper report: every grid of reports/paper, then report.py
python study.py paper --only table4,cfg     # a subset of its entries (grid names)
python study.py paper --dry-run             # what would run, and its estimated cost from finished runs
python study.py paper --jobs 2 -- data=paper vocab=paper evaluation=paper   # overrides after -- apply to every run
python study.py paper --plan [--half-width 1]   # the seeds x test scenes each claim needs, and their cost

The data is labeled once; trainings run first, `--jobs` side by side with cores / jobs torch threads each;
each trained model's inference-only points then run in one process per model (one pass over the split).
What a finished run already has is skipped — in the run store or in the report's committed evidence
(`<out>/evidence`), so a study grows across machines and sessions: adding seeds to a grid runs only the new
seeds — and a cut-off training resumes: run the command again after a stop. Costs are estimated from the
recorded seconds of finished runs (the evidence's included). One progress bar shows the estimated seconds
done and left; every task logs to <tracking.root>/study/logs/.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from flowr2a.config_renames import exit_if_renamed
from flowr2a.data.pipeline import available_cores
from flowr2a.reports import claims
from flowr2a.reports.evidence import EVIDENCE_DIR
from flowr2a.reports.results import ResultsByGrid
from flowr2a.study.plan import STUDIES, plan_study, study_grids
from flowr2a.study.runner import label_once, run_plan
from flowr2a.tracking.run_store import RunStore

ROOT = Path(__file__).resolve().parent


def half_widths(value: str) -> tuple[float, ...]:
    try:
        widths = tuple(float(v) for v in value.split(","))
    except ValueError:
        widths = ()
    if not widths or not all(0 < w < 100 for w in widths):
        raise argparse.ArgumentTypeError(
            f"{value!r}: comma-separated half-widths in points, each in (0, 100)"
        )
    return widths


def positive(value: str) -> int:
    number = int(value) if value.lstrip("-").isdigit() else None
    if number is None or number < 1:
        raise argparse.ArgumentTypeError(f"{value!r}: a positive integer (the processes run side by side)")
    return number


def arguments(argv=None) -> argparse.Namespace:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--") if "--" in argv else len(argv)
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("study", choices=sorted(STUDIES), help="the named study (a report's grids)")
    parser.add_argument("--only", default=None, help="comma-separated entries (grids) of the study to run")
    parser.add_argument("--jobs", type=positive, default=None, help="processes side by side (default: cores)")
    parser.add_argument("--root", default="outputs/runs", help="the run store (tracking.root)")
    parser.add_argument("--out", default="reports/paper", help="where the report goes")
    parser.add_argument("--dry-run", action="store_true", help="list what would run and its estimated cost")
    parser.add_argument("--no-report", action="store_true", help="run the grids only")
    parser.add_argument(
        "--plan",
        action="store_true",
        help="print each claim's power plan (seeds x test scenes, cost) and stop",
    )
    parser.add_argument(
        "--half-width", type=half_widths, default=claims.HALF_WIDTHS,
        help="comma-separated CI half-widths in points the plan prices (default 1,2)",
    )  # fmt: skip
    args = parser.parse_args(argv[:split])
    args.overrides = argv[split + 1 :]
    exit_if_renamed(args.overrides)
    return args


def describe(plan) -> str:
    lines = [
        f"study: {len(plan.points)} points in {len(plan.grids)} grids ({', '.join(plan.grids)}); "
        f"{len(plan.done)} done, {len(plan.trainings)} trainings and "
        f"{sum(len(t.points) for t in plan.evaluations)} inference-only points in {len(plan.evaluations)} "
        f"evaluation processes to run, estimated {plan.estimate / 60:.1f} min of task time"
    ]
    for task in plan.tasks:
        lines.append(f"  {task.estimate:7.0f} s  ({task.estimated_from})  {task.name}")
    return "\n".join(lines)


def power_plan(store: RunStore, overrides: list[str], widths: tuple[float, ...]) -> str:
    """Each claim's variance components and the seeds x test scenes its CI half-widths need (claims.md's
    power section, from the same runs)."""
    results_of = ResultsByGrid(store, overrides)
    answers = [claims.answer(claim, results_of) for claim in claims.CLAIMS]
    lines = claims.power_lines(answers, widths, local_checkpoints=True)
    unanswered = [f"  {a.claim.text}: {a.verdict}" for a in answers if a.difference is None]
    if unanswered:
        lines += ["", "Not planned (no runs, or no per-scene metrics, to estimate from):", *unanswered]
    return "\n".join(lines).strip() + "\n"


def main(argv=None) -> int:
    args = arguments(argv)
    jobs = args.jobs or available_cores()
    try:
        grids = study_grids(args.study, args.only.split(",") if args.only is not None else None)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    root = Path(args.root).resolve()
    store = RunStore(root, Path(args.out) / EVIDENCE_DIR)  # what the committed evidence holds is done
    if args.plan:
        print(power_plan(store, args.overrides, args.half_width))
        return 0
    base = [*args.overrides, f"tracking.root={root}"]
    plan = plan_study(grids, base, store)
    print(describe(plan))
    if args.dry_run:
        return 0
    threads = max(1, available_cores() // jobs)
    if plan.tasks:
        label_once(plan, jobs)
    failed = run_plan(plan, jobs, threads, root, root / "study" / "logs")
    for task, log in failed:
        print(f"failed: {task.name} (log: {log})")
    if not args.no_report:
        grids_arg = [] if args.only is None else ["--grids", ",".join(grids)]
        command = [
            sys.executable,
            str(ROOT / "report.py"),
            "--root",
            args.root,
            "--out",
            args.out,
            *grids_arg,
        ]
        subprocess.run([*command, "--", *args.overrides], check=True)  # in the caller's directory
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
