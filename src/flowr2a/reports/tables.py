"""The paper's tables from grid results, in Markdown and LaTeX (booktabs), each cell the mean over seeds
(x 100 for scores, as the paper prints them) with its 95 % CI over seeds and test scenes `[low, high]`
where the runs stored per-scene metrics, else +- the std over seeds; `(n/3)` where seeds are missing and
`missing` where no run is found."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from flowr2a.reports.results import Cell, GridResults


@dataclass(frozen=True)
class Column:
    label: str
    metric: str
    scale: float = 100.0  # scores are printed x 100 as in the paper; latency in ms as it is
    digits: int = 1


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


def format_cell(cell: Cell, digits: int, latex: bool = False) -> str:
    """`mean [low, high]` (the 95 % CI over seeds and scenes) where the runs stored per-scene metrics, else
    `mean ± std` over seeds."""
    if cell.missing:
        return r"\textit{missing}" if latex else "missing"
    if (ci := cell.ci) is not None:
        text = f"{cell.mean:.{digits}f} [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"
    else:
        pm = r" \pm " if latex else " ± "
        text = f"{cell.mean:.{digits}f}{pm}{cell.std:.{digits}f}"
        text = f"${text}$" if latex else text
    if len(cell.values) < cell.expected:
        text += f" ({len(cell.values)}/{cell.expected})"
    return text


def table_cells(spec: TableSpec, results: GridResults) -> tuple[list[str], list[str], list[list]]:
    """(row labels, column labels, cells[row][column]) in the spec's layout."""
    settings = [p for p in results.settings() if spec.keep(p)]
    if spec.order:
        settings.sort(key=spec.order)
    grid = [[results.cell(s, c.metric, c.scale) for c in spec.columns] for s in settings]
    rows, columns = [spec.settings(s) for s in settings], [c.label for c in spec.columns]
    if spec.transpose:
        return columns, rows, [list(r) for r in zip(*grid)] if grid else []
    return rows, columns, grid


def digits_of(spec: TableSpec, row: int, column: int) -> int:
    return spec.columns[row if spec.transpose else column].digits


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
            + " | ".join(format_cell(c, digits_of(spec, i, j)) for j, c in enumerate(line))
            + " |"
        )
    if any(c.scenes is not None for line in cells for c in line):
        lines += ["", CI_NOTE]
    return "\n".join(lines) + "\n"


CI_NOTE = ("`a [b, c]`: the mean over seeds and test scenes and its 95 % CI (bootstrap resampling the seeds "
           "and the scenes); `a ± s`: the mean and std over seeds, for runs without per-scene metrics.")  # fmt: skip


def latex(spec: TableSpec, results: GridResults) -> str:
    rows, columns, cells = table_cells(spec, results)
    body = [
        r"\begin{table}[t]", r"\centering", rf"\caption{{{spec.caption}}}", rf"\label{{tab:{spec.name}}}",
        r"\begin{tabular}{l" + "c" * len(columns) + "}", r"\toprule",
        " & " + " & ".join(_tex(c) for c in columns) + r" \\", r"\midrule",
    ]  # fmt: skip
    for i, (label, line) in enumerate(zip(rows, cells)):
        cells_tex = " & ".join(format_cell(c, digits_of(spec, i, j), latex=True) for j, c in enumerate(line))
        body.append(f"{_tex(label)} & {cells_tex} " + r"\\")
    body += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(body) + "\n"


def _tex(text: str) -> str:
    return text.replace("%", r"\%").replace("_", r"\_").replace("±", r"$\pm$").replace("σ", r"$\sigma$")  # noqa: RUF001
