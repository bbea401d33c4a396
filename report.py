"""Regenerate the paper's tables (Markdown + LaTeX) and figures (PNG) from the run store only.

python report.py                                   # outputs/runs + reports/paper/evidence -> reports/paper
python report.py --root /shared/runs --out reports/cluster -- data=paper vocab=paper evaluation=paper model=paper
python report.py --no-qualitative                  # tables and curves only (no checkpoint is loaded)
python report.py --grids table1,proposal_quality   # only these grids' entries; the index keeps the others

Each table and figure is made of the finished runs of one named grid (conf/grid/), found by the run
fingerprint each grid point must have, so a run counts wherever it came from and a missing one shows as
`missing`. The overrides after `--` are those the grids were run with (the training config, e.g.
data=paper); bookkeeping keys (tracking.root, data.root, workers) do not matter.

The runs come from the run store and from the report's committed evidence (`<out>/evidence`: the records and
per-scene metrics of every run the report uses, refreshed after each report), so a fresh clone without the
run store reproduces the committed report. An entry that would show more missing runs than the one already
there is not replaced (the old one is kept and named); a report that finds no run at all writes nothing and
exits non-zero. `claims.md` answers the paper's claims by the rule of `flowr2a/reports/claims.py`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from flowr2a.config_renames import exit_if_renamed  # noqa: E402
from flowr2a.data.store_files import StoreError  # noqa: E402
from flowr2a.reports import claims  # noqa: E402
from flowr2a.reports.catalogue import PLANNERS, TABLES, param  # noqa: E402
from flowr2a.reports.claims_figure import claims_figure  # noqa: E402
from flowr2a.reports.entries import FIGURES, report_grids  # noqa: E402
from flowr2a.reports.evidence import EVIDENCE_DIR, used_records, write_evidence  # noqa: E402
from flowr2a.reports.grid_points import grid_points  # noqa: E402
from flowr2a.reports.results import GridResults, ResultsByGrid  # noqa: E402
from flowr2a.reports.tables import latex, markdown  # noqa: E402
from flowr2a.tracking.run_store import RunStore  # noqa: E402


def arguments(argv=None) -> argparse.Namespace:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--") if "--" in argv else len(argv)
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--root", default=None, help="the run store (tracking.root; default outputs/runs)")
    parser.add_argument("--out", default="reports/paper")
    parser.add_argument(
        "--evidence", default=None, help="the committed evidence read with the store (default <out>/evidence)"
    )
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
    exit_if_renamed(args.overrides)
    args.grids = selected_grids(args.grids)
    if args.root is not None and not Path(args.root).is_dir():
        raise SystemExit(
            f"--root {args.root}: no such run store (a folder of run records); nothing was written"
        )
    args.root = args.root or "outputs/runs"
    args.evidence = Path(args.evidence or Path(args.out) / EVIDENCE_DIR)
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


def missing_count(row: str | None) -> int | None:
    """The missing runs an index row reports (`all runs present`: 0), None where it reports none."""
    status = (row or "").rstrip(" |").rsplit("|", 1)[-1].strip()
    if status == "all runs present":
        return 0
    head = status.split(" of ", 1)[0]
    return int(head) if " runs missing" in status and head.isdigit() else None


def missing_line(results: GridResults) -> str:
    missing = results.missing_runs()
    if not missing:
        return "all runs present"
    shown = "; ".join(" ".join([*(f"{k}={v}" for k, v in p.params), f"seed={p.seed}"]) for p in missing[:3])
    return f"{len(missing)} of {len(results.points)} runs missing ({shown}" + (
        "; ...)" if len(missing) > 3 else ")"
    )


SEED_0 = "seed 0 of each planner"
CLAIMS_ENTRY = "claims"  # the index's name of the claims entry (made of several grids)


def qualitative_entries(store: RunStore, args):
    """The BEV figures of seed 0 of each planner (they load its checkpoint): `write` None where a checkpoint
    is not on this machine (a fresh clone has the evidence only), so the committed figures are kept."""
    from flowr2a.reports.qualitative import qualitative_grid, sampling_space_grid

    scenes = [int(s) for s in args.scenes.split(",")]
    results = GridResults(store, grid_points("proposal_quality", args.overrides))
    methods = {
        PLANNERS[param(s, "model")]: r for s in results.settings() if (r := results.record(s, 0)) is not None
    }
    loadable = all(
        Path((r.get("training") or {}).get("checkpoint") or "").is_file() for r in methods.values()
    )
    if methods:
        shows = (
            f"BEV proposals of {', '.join(methods)} on test scenes {scenes}, coloured by PDMS; blue: selected"
        )
        draw = lambda out: qualitative_grid(methods, scenes, out / "fig_qualitative.png")
        yield "fig_qualitative.png", "proposal_quality", shows, draw if loadable else None, SEED_0
    if flowr2a := methods.get("FlowR2A"):
        shows = f"FlowR2A's 64 proposals on test scene {scenes[0]} for fixed r_high (columns) x t_init (rows)"
        draw = lambda out: sampling_space_grid(
            flowr2a, scenes[0], (0.8, 0.85, 0.9, 0.95, 1.0), (0.75, 0.8, 0.85, 0.9, 0.95),
            out / "fig_sampling_space_proposals.png",
        )  # fmt: skip
        yield (
            "fig_sampling_space_proposals.png",
            "proposal_quality",
            shows,
            draw if loadable else None,
            SEED_0,
        )


def runs_from(grid: str, extra: str) -> str:
    if grid == CLAIMS_ENTRY:
        return f"`python study.py paper` (grids {', '.join(claims.claim_grids())})"
    return f"`python train.py -m grid={grid}{extra}`"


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
    made = {  # an entry kept as it was (grid None) keeps its row
        file: previous[file]
        if grid is None
        else f"| [{file}]({file}) | {shows} | {runs_from(grid, extra)} | {status} |"
        for file, grid, shows, status in entries
        if grid is not None or file in previous
    }
    rows = {**previous, **made} if grids else made  # a dict keeps the first place of a key it updates
    lines += list(rows.values())
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    args = arguments(argv)
    store = RunStore(Path(args.root), args.evidence)  # every record read and checked first; corrupt: an error
    out = Path(args.out)
    previous = kept_rows(out / "README.md")
    results_of = ResultsByGrid(store, args.overrides)

    wanted = [g for g in report_grids() if g in args.grids]
    if not any(r is not None for g in wanted for r in results_of(g).records.values()):
        raise SystemExit(
            f"no finished run of the grids {', '.join(wanted)} in {args.root} or {args.evidence} "
            f"({len(store.records)} records read): nothing was written to {out}"
        )
    out.mkdir(parents=True, exist_ok=True)
    entries, kept = [], []
    for file, grid, shows, write, status in report_entries(args, results_of, store):
        results = results_of(grid)
        was, now = missing_count(previous.get(file)), len(results.missing_runs())
        if write is None or ((out / file).is_file() and was is not None and now > was):
            why = "its checkpoints are not here" if write is None else f"{now} runs missing now, {was} in it"
            kept.append(f"{file} ({why}: the report's version kept)")
            entries.append((file, None, None, None))
            continue
        try:
            write(out)
        except StoreError as error:  # a BEV figure needs the labeled scenes: not on every machine
            kept.append(f"{file} (cannot be drawn here: {str(error)[:160]}: the report's version kept)")
            entries.append((file, None, None, None))
            continue
        entries.append((file, grid, shows, status or missing_line(results)))
    claim_grids = claims.claim_grids()
    if any(g in args.grids for g in claim_grids):
        answers = [claims.answer(claim, results_of) for claim in claims.CLAIMS]
        (out / "claims.md").write_text(claims.markdown(answers))
        claims_figure(answers, out / "fig_claims.png")
        entries.append(("claims.md", CLAIMS_ENTRY, "each paper claim: the mean difference with its CI (the seed as "
                        "the unit), P(a > b) and ties, a verdict by a stated rule and after Holm's adjustment, "
                        "and the seeds x test scenes each would need", claims_line(answers)))  # fmt: skip
        entries.append(("fig_claims.png", CLAIMS_ENTRY, "each claim's a - b with its 95 % CI, coloured by its "
                        "verdict", claims_line(answers)))  # fmt: skip
    (out / "README.md").write_text(index(entries, args, previous))
    written = write_evidence(used_records(results_of.made.values()), args.evidence)
    print(f"{len(entries) - len(kept)} tables and figures -> {out} (from {len(store.records)} records; "
          f"{written} runs written to the evidence {args.evidence})")  # fmt: skip
    for line in kept:
        print(f"not replaced: {line}")


def report_entries(args, results_of, store: RunStore):
    """(file, grid, what it shows, write(out), status or None for the grid's missing runs) of every entry
    the arguments select, in report order."""
    for spec in (spec for spec in TABLES if spec.grid in args.grids):

        def write(out, spec=spec):
            (out / f"{spec.name}.md").write_text(markdown(spec, results_of(spec.grid)))
            (out / f"{spec.name}.tex").write_text(latex(spec, results_of(spec.grid)))

        yield f"{spec.name}.md", spec.grid, spec.caption + f" ([LaTeX]({spec.name}.tex))", write, None
    for file, grid, draw, shows in (figure for figure in FIGURES if figure[1] in args.grids):
        yield (
            file,
            grid,
            shows,
            lambda out, draw=draw, grid=grid, file=file: draw(results_of(grid), out / file),
            None,
        )
    if not args.no_qualitative and "proposal_quality" in args.grids:
        yield from qualitative_entries(store, args)


def claims_line(answers) -> str:
    adjusted = claims.with_holm(answers)
    return (f"{claims.verdict_counts(a.verdict for a in answers)}; after Holm: "
            f"{claims.verdict_counts(a.holm or a.verdict for a in adjusted)}")  # fmt: skip


if __name__ == "__main__":
    main()
