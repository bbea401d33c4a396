"""A run's training curves, drawn from Lightning's CSV log (`<run>/logs/version_*/metrics.csv`): every loss
it logged against the epoch, one panel per group (`val/decoder/...`, `val/selector/...`, ...), so two runs'
pictures compare at a glance in MLflow's artifact view.

Only matplotlib's object API with the Agg canvas is used (no pyplot), as in `flowr2a.viz.bev`.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

INDEX_COLUMNS = ("epoch", "step")
PANELS_PER_ROW = 3


def read_log(csv_path: Path) -> pd.DataFrame:
    """The CSV log with one row per (epoch, step): Lightning writes each logging call as its own row, with
    the other columns empty. An empty file (a run killed before its first log) has no rows."""
    try:
        log = pd.read_csv(csv_path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame(columns=list(INDEX_COLUMNS))
    return log.groupby(list(INDEX_COLUMNS), as_index=False).first()


def curve_groups(columns) -> dict[str, list[str]]:
    """Metric columns by panel: the name without its last part (`val/decoder/flow` -> `val/decoder`)."""
    groups: dict[str, list[str]] = {}
    for column in columns:
        if column not in INDEX_COLUMNS:
            groups.setdefault(column.rpartition("/")[0] or column, []).append(column)
    return groups


def draw_training_curves(log: pd.DataFrame, title: str) -> Figure:
    """`log` as `read_log` gives it, with at least one metric column."""
    groups = curve_groups(log.columns)
    columns = min(len(groups), PANELS_PER_ROW)
    rows = -(-len(groups) // PANELS_PER_ROW)
    figure = Figure(figsize=(4.0 * columns, 3.0 * rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax, (group, names) in zip(axes, groups.items()):
        for column in names:
            points = log[["epoch", column]].dropna()
            ax.plot(points["epoch"], points[column], marker="o", label=column.removeprefix(group + "/"))
        ax.set(title=group, xlabel="epoch")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(fontsize="x-small")
    for ax in axes[len(groups) :]:
        ax.set_visible(False)
    figure.suptitle(title)
    return figure
