"""The paper's tables from grid results, in Markdown and LaTeX (booktabs), each cell the mean over seeds
(x 100 for scores, as the paper prints them) with its 95 % CI, the seed as the unit, `[low, high]` where
the runs stored per-scene metrics, else +- the std over seeds; `(n/3)` where seeds are missing, `missing`
where no run is found, and the marks of `provenance` where the runs came from a dirty tree or several
revisions."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flowr2a.reports.provenance import DIRTY_MARK, LEGEND, MIXED_MARK
from flowr2a.reports.results import Cell, GridResults


@dataclass(frozen=True)
class Column:
    label: str
    metric: str
    scale: float = 100.0  # scores are printed x 100 as in the paper; latency in ms as it is
    digits: int = 1

    @property
    def bounds(self) -> tuple[float, float] | None:
        """Where the column's values can lie: a score x 100 in [0, 100] (a CI is shown clipped to it: the
        true value lies inside, so clipping changes no coverage)."""
        return (0.0, 100.0) if self.scale == 100.0 else None


@dataclass(frozen=True)
class TableSpec:
    name: str
    caption: str
    grid: str
    columns: tuple[Column, ...]
    settings: Callable[[tuple], str]  # a point's params -> its row label (or column label, if transposed)
    keep: Callable[[tuple], bool] = lambda params: True  # which settings of the grid the table shows
    transpose: bool = False  # settings as columns and metrics as rows (Table 4's layout)
    order: Callable[[tuple], object] | None = None
    labels_from_runs: bool = False  # `settings(params, runs)`: the row label reads the setting's run records


def format_cell(cell: Cell, column: Column, latex: bool = False) -> str:
    """`mean [low, high]` (the 95 % CI, the seed as the unit; ONE_SEED marks a CI over the test scenes of a
    single model) where the runs stored per-scene metrics, else `mean ± std` over seeds; then the cell's
    provenance marks."""
    if cell.missing:
        return r"\textit{missing}" if latex else "missing"
    digits = column.digits
    if (interval := cell.interval) is not None:
        low, high = np.clip((interval.low, interval.high), *(column.bounds or (-np.inf, np.inf)))
        one_seed = "" if interval.seeds_vary else ONE_SEED
        text = f"{cell.mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]{one_seed}"
    else:
        pm = r" \pm " if latex else " ± "
        text = f"{cell.mean:.{digits}f}{pm}{cell.std:.{digits}f}"
        text = f"${text}$" if latex else text
    if len(cell.values) < cell.expected:
        text += f" ({len(cell.values)}/{cell.expected})"
    text += cell.provenance.mark
    return _tex_marks(text) if latex else text


def table_cells(spec: TableSpec, results: GridResults) -> tuple[list[str], list[str], list[list]]:
    """(row labels, column labels, cells[row][column]) in the spec's layout."""
    settings = [p for p in results.settings() if spec.keep(p)]
    if spec.order:
        settings.sort(key=spec.order)
    grid = [[results.cell(s, c.metric, c.scale) for c in spec.columns] for s in settings]
    rows, columns = [row_label(spec, results, s) for s in settings], [c.label for c in spec.columns]
    if spec.transpose:
        return columns, rows, [list(r) for r in zip(*grid)] if grid else []
    return rows, columns, grid


def row_label(spec: TableSpec, results: GridResults, params: tuple) -> str:
    if not spec.labels_from_runs:
        return spec.settings(params)
    runs = [r for p, r in results.records.items() if p.params == params and r is not None]
    return spec.settings(params, runs)


def column_of(spec: TableSpec, row: int, column: int) -> Column:
    return spec.columns[row if spec.transpose else column]


def markdown(spec: TableSpec, results: GridResults) -> str:
    rows, columns, cells = table_cells(spec, results)
    lines = [
        f"**{spec.caption}**",
        "",
        "| | " + " | ".join(columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for i, (label, line) in enumerate(zip(rows, cells)):
        lines.append(
            f"| {label} | "
            + " | ".join(format_cell(c, column_of(spec, i, j)) for j, c in enumerate(line))
            + " |"
        )
    found = [c for line in cells for c in line if not c.missing]
    if any(c.scenes is not None for c in found):
        lines += ["", CI_NOTE]
    if any(c.provenance.mark for c in found):
        lines += ["", LEGEND]
    return "\n".join(lines) + "\n"


ONE_SEED = "¹"
CI_NOTE = ("`a [b, c]`: the mean over seeds and test scenes and its 95 % CI with the seed (the trained model) as "
           "the unit: a t interval from the seed x scene variance components (`flowr2a/reports/statistics.py`), "
           "clipped to a score's range 0-100; "
           f"{ONE_SEED}: one seed, the CI covers that model's test scenes only, not another training; `a ± s`: "
           "the mean and std over seeds, for runs without per-scene metrics.")  # fmt: skip


def latex(spec: TableSpec, results: GridResults) -> str:
    rows, columns, cells = table_cells(spec, results)
    body = [
        r"\begin{table}[t]", r"\centering", rf"\caption{{{spec.caption}}}", rf"\label{{tab:{spec.name}}}",
        r"\begin{tabular}{l" + "c" * len(columns) + "}", r"\toprule",
        " & " + " & ".join(_tex(c) for c in columns) + r" \\", r"\midrule",
    ]  # fmt: skip
    for i, (label, line) in enumerate(zip(rows, cells)):
        cells_tex = " & ".join(format_cell(c, column_of(spec, i, j), latex=True) for j, c in enumerate(line))
        body.append(f"{_tex(label)} & {cells_tex} " + r"\\")
    body += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(body) + "\n"


def _tex(text: str) -> str:
    escaped = text.replace("%", r"\%").replace("_", r"\_").replace("±", r"$\pm$")
    return _tex_marks(escaped.replace("σ", r"$\sigma$"))  # noqa: RUF001


def _tex_marks(text: str) -> str:
    return (
        text.replace(ONE_SEED, r"$^1$").replace(DIRTY_MARK, r"$^\dagger$").replace(MIXED_MARK, r"$^\ddagger$")
    )
