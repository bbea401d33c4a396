"""Regenerate the paper's tables (Markdown + LaTeX) and figures (PNG) from the run store only.

python report.py                                   # outputs/runs -> reports/paper (overwrites the report)
python report.py --root /shared/runs --out reports/cluster -- data=paper vocab=paper model=paper
python report.py --no-qualitative                  # tables and curves only (no checkpoint is loaded)
python report.py --grids table1,proposal_quality   # only these grids' entries; the index keeps the others

Each table and figure is made of the finished runs of one named grid (conf/grid/), found by the run
fingerprint each grid point must have, so a run counts wherever it came from and a missing one shows as
`missing`. The overrides after `--` are those the grids were run with (the training config, e.g.
data=paper); bookkeeping keys (tracking.root, data.root, workers) do not matter.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from flowr2a.reports.catalogue import PLANNERS, TABLES, param  # noqa: E402
from flowr2a.reports.entries import FIGURES, report_grids  # noqa: E402
from flowr2a.reports.grid_points import grid_points  # noqa: E402
from flowr2a.reports.results import GridResults  # noqa: E402
from flowr2a.reports.tables import latex, markdown  # noqa: E402
from flowr2a.tracking.run_store import RunStore  # noqa: E402


def arguments(argv=None) -> argparse.Namespace:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--") if "--" in argv else len(argv)
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--root", default="outputs/runs", help="the run store (tracking.root)")
    parser.add_argument("--out", default="reports/paper")
    parser.add_argument(
        "--no-qualitative", action="store_true", help="skip the BEV figures (they load checkpoints)"
    )
    parser.add_argument("--scenes", default="0,40,80,120", help="test scene indices of the BEV figures")
    parser.add_argument(
        "--grids",
        default=None,
        help="comma-separated grids to regenerate; the other entries of an existing report are kept as they are",
    )
    args = parser.parse_args(argv[:split])
    args.overrides = argv[split + 1 :]
    args.grids = selected_grids(args.grids)
    return args


def selected_grids(value: str | None) -> frozenset[str]:
    if value is None:
        return frozenset(report_grids())
    names = [name.strip() for name in value.split(",") if name.strip()]
    unknown = [name for name in names if name not in report_grids()]
    if unknown or not names:
        raise SystemExit(
            f"--grids {value!r}: unknown grid(s) {unknown}; allowed: {', '.join(report_grids())}"
        )
    return frozenset(names)


def kept_rows(readme: Path) -> dict[str, str]:
    """The rows of an existing index, by file name (`| [file](file) | ...`)."""
    if not readme.is_file():
        return {}
    rows = [line for line in readme.read_text().splitlines() if line.startswith("| [")]
    return {row[3 : row.index("]")]: row for row in rows}


def missing_line(results: GridResults) -> str:
    missing = results.missing_runs()
    if not missing:
        return "all runs present"
    shown = "; ".join(" ".join([*(f"{k}={v}" for k, v in p.params), f"seed={p.seed}"]) for p in missing[:3])
    return f"{len(missing)} of {len(results.points)} runs missing ({shown}" + (
        "; ...)" if len(missing) > 3 else ")"
    )


def qualitative(store: RunStore, base: list[str], out: Path, scenes: list[int]) -> list[tuple[str, str, str]]:
    from flowr2a.reports.qualitative import qualitative_grid, sampling_space_grid

    results = GridResults(store, grid_points("proposal_quality", base))
    methods = {
        PLANNERS[param(s, "model")]: r for s in results.settings() if (r := results.record(s, 0)) is not None
    }
    made = []
    if methods:
        qualitative_grid(methods, scenes, out / "fig_qualitative.png")
        made.append(("fig_qualitative.png", "proposal_quality",
                     f"BEV proposals of {', '.join(methods)} on test scenes {scenes}, coloured by PDMS; blue: selected"))  # fmt: skip
    flowr2a = methods.get("FlowR2A")
    if flowr2a:
        sampling_space_grid(flowr2a, scenes[0], (0.8, 0.85, 0.9, 0.95, 1.0), (0.75, 0.8, 0.85, 0.9, 0.95),
                            out / "fig_sampling_space_proposals.png")  # fmt: skip
        made.append(("fig_sampling_space_proposals.png", "proposal_quality",
                     f"FlowR2A's 64 proposals on test scene {scenes[0]} for fixed r_high (columns) x t_init (rows)"))  # fmt: skip
    return made


def index(entries: list[tuple[str, str, str, str]], args, previous: dict[str, str]) -> str:
    """The README of the report: one row per entry made now; with --grids, the rows of the other grids'
    entries stay as the previous index had them, and every row keeps its place."""
    extra = (" " + " ".join(args.overrides)) if args.overrides else ""
    grids = "" if args.grids == frozenset(report_grids()) else f" --grids {','.join(sorted(args.grids))}"
    report = f"python report.py --root {args.root} --out {args.out}{grids}" + (
        f" -- {' '.join(args.overrides)}" if args.overrides else ""
    )
    kept = "; the rows of other grids are kept from an earlier report" if grids and previous else ""
    lines = ["# Paper tables and figures", "", f"Regenerated from the run store `{args.root}` by `{report}`{kept}.",
             "Each entry is made of the finished runs of one grid; run the grid first (it skips what is done).", "",
             "| file | shows | runs from | status |", "|---|---|---|---|"]  # fmt: skip
    made = {
        file: f"| [{file}]({file}) | {shows} | `python train.py -m grid={grid}{extra}` | {status} |"
        for file, grid, shows, status in entries
    }
    rows = {**previous, **made} if grids else made  # a dict keeps the first place of a key it updates
    lines += list(rows.values())
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    args = arguments(argv)
    store = RunStore(Path(args.root))  # every record read and checked first; a corrupt one is an error
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    previous = kept_rows(out / "README.md")
    entries, cache = [], {}

    def results_of(grid: str) -> GridResults:
        if grid not in cache:
            cache[grid] = GridResults(store, grid_points(grid, args.overrides))
        return cache[grid]

    for spec in (spec for spec in TABLES if spec.grid in args.grids):
        results = results_of(spec.grid)
        (out / f"{spec.name}.md").write_text(markdown(spec, results))
        (out / f"{spec.name}.tex").write_text(latex(spec, results))
        entries.append(
            (
                f"{spec.name}.md",
                spec.grid,
                spec.caption + f" ([LaTeX]({spec.name}.tex))",
                missing_line(results),
            )
        )
    for file, grid, draw, shows in (figure for figure in FIGURES if figure[1] in args.grids):
        draw(results_of(grid), out / file)
        entries.append((file, grid, shows, missing_line(results_of(grid))))
    if not args.no_qualitative and "proposal_quality" in args.grids:
        scenes = [int(s) for s in args.scenes.split(",")]
        for file, grid, shows in qualitative(store, args.overrides, out, scenes):
            entries.append((file, grid, shows, "seed 0 of each planner"))
    (out / "README.md").write_text(index(entries, args, previous))
    print(f"{len(entries)} tables and figures -> {out} (from {len(store.records)} records)")


if __name__ == "__main__":
    main()
