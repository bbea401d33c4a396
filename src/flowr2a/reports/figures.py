"""The paper's curves from grid results, as PNG: the mean over seeds and test scenes with its 95 % CI band
(`Cell.band`: mean +- seed std for runs without per-scene metrics); a point without runs is left out of its
line and named in the figure, never drawn as a value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flowr2a.reports.catalogue import PLANNERS, REWARD_CELLS, SIGMA_CELLS, param
from flowr2a.reports.results import GridResults

SCORES = (("PDMS", "pdms"), ("EP (v1)", "ep_v1"), ("TTC (v1)", "ttc_v1"))


def new_figure(
    panels: int, width: float = 5.0, height: float = 4.0, per_row: int | None = None
) -> tuple[Figure, list]:
    """A figure of `panels` axes, `per_row` to a row (default: all in one row), each width x height inches."""
    columns = min(panels, per_row or panels)
    rows = -(-panels // columns)
    figure = Figure(figsize=(width * columns, height * rows), dpi=130, layout="constrained")
    FigureCanvasAgg(figure)
    return figure, [figure.add_subplot(rows, columns, i + 1) for i in range(panels)]


def curve(ax, results: GridResults, settings: list[tuple], x_of, metric: str, label: str) -> list[str]:
    """One line over `settings` with its CI band; returns the labels of the x values that have no run."""
    xs, means, bands, missing = [], [], [], []
    for s in sorted(settings, key=x_of):
        cell = results.cell(s, metric, 100.0)
        if cell.missing:
            missing.append(f"{label} @ {x_of(s):g}")
            continue
        xs.append(x_of(s))
        means.append(cell.mean)
        bands.append(cell.band)
    if xs:
        (line,) = ax.plot(xs, means, marker="o", label=label)
        low, high = np.transpose(bands)
        ax.fill_between(xs, low, high, color=line.get_color(), alpha=0.2)
    return missing


def finish(figure: Figure, axes: list, path: Path, missing: list[str]) -> Path:
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    if missing:
        figure.suptitle("missing runs: " + ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else ""),
                        fontsize=8, color="firebrick")  # fmt: skip
    figure.savefig(path)
    return path


def reward_target(results: GridResults, path: Path) -> Path:
    figure, axes = new_figure(2)
    missing = []
    for ax, cells, title in ((axes[0], REWARD_CELLS, "granularity"), (axes[1], SIGMA_CELLS, "noise scale")):
        for cell, label in cells.items():
            settings = [s for s in results.settings() if param(s, "cell") == cell]
            missing += curve(ax, results, settings, lambda s: float(param(s, "sampling.s_min")),
                             "selected@all/pdms", label)  # fmt: skip
        ax.set(xlabel="target PDM score in r_high", ylabel="single-proposal PDMS", title=f"reward {title}")
    return finish(figure, axes, path, missing)


def scores_over(results: GridResults, path: Path, key: str, **labels) -> Path:
    """PDMS, EP and TTC (with their CI bands) against the swept config `key`."""
    figure, axes = new_figure(1)
    missing = []
    for label, metric in SCORES:
        missing += curve(axes[0], results, results.settings(), lambda s: float(param(s, key)),
                         f"selected@all/{metric}", label)  # fmt: skip
    axes[0].set(**labels)
    return finish(figure, axes, path, missing)


def cfg_scale(results: GridResults, path: Path) -> Path:
    return scores_over(results, path, "sampling.cfg_scale", xlabel="CFG scale w",
                       ylabel="score x 100 (single proposal)", title="classifier-free guidance")  # fmt: skip


def selector_effect(results: GridResults, path: Path, counts=(1, 2, 4, 8, 16, 32, 60)) -> Path:
    """PDMS, EP, TTC of the pick among the first k proposals (one evaluation per seed records every k)."""
    figure, axes = new_figure(1)
    (setting,) = results.settings() or [()]
    missing = []
    for label, metric in SCORES:
        cells = {k: results.cell(setting, f"selected@{'all' if k == counts[-1] else k}/{metric}", 100.0)
                 for k in counts}  # fmt: skip
        present = [k for k, c in cells.items() if not c.missing]
        missing += [f"{label} @ {k}" for k in counts if k not in present]
        if present:
            means = [cells[k].mean for k in present]
            low, high = np.transpose([cells[k].band for k in present])
            (line,) = axes[0].plot(present, means, marker="o", label=label)
            axes[0].fill_between(present, low, high, color=line.get_color(), alpha=0.2)
    axes[0].set(
        xscale="log", xlabel="proposals scored by the selector", ylabel="score x 100", title="mode selector"
    )
    return finish(figure, axes, path, missing)


def sampling_space(results: GridResults, path: Path) -> Path:
    """PDMS over r_high's [s_min, 1] x t_init's [t_min, 0.9]: a heat map with each cell's mean and CI."""
    s_values = sorted({float(param(s, "sampling.s_min")) for s in results.settings()})
    t_values = sorted({float(param(s, "sampling.t_min")) for s in results.settings()})
    grid = np.full((len(t_values), len(s_values)), np.nan)
    labels = np.full(grid.shape, "missing", dtype=object)
    for s in results.settings():
        cell = results.cell(s, "selected@all/pdms", 100.0)
        i = t_values.index(float(param(s, "sampling.t_min")))
        j = s_values.index(float(param(s, "sampling.s_min")))
        if not cell.missing:
            grid[i, j] = cell.mean
            labels[i, j] = f"{cell.mean:.1f}\n[{cell.band[0]:.1f}, {cell.band[1]:.1f}]"
    figure, axes = new_figure(1, 6.0)
    ax = axes[0]
    image = ax.imshow(grid, cmap="RdYlGn", origin="lower", aspect="auto")
    for (i, j), label in np.ndenumerate(labels):
        ax.text(j, i, label, ha="center", va="center", fontsize=7)
    ax.set(xticks=range(len(s_values)), xticklabels=[f"[{v:g}, 1]" for v in s_values],
           yticks=range(len(t_values)), yticklabels=[f"[{v:g}, 0.9]" for v in t_values],
           xlabel="r_high target range", ylabel="t_init range", title="sampling space: PDMS (10 proposals)")  # fmt: skip
    figure.colorbar(image, ax=ax, label="PDMS x 100")
    figure.savefig(path)
    return path


def objective_balance(results: GridResults, path: Path) -> Path:
    return scores_over(results, path, "sampling.s_min", xlabel="s_min of r_high ~ U[s_min, s_min + 0.05]",
                       ylabel="score x 100 (16 proposals)", title="inference-time objective balancing")  # fmt: skip


def topk_comparison(results: GridResults, path: Path) -> Path:
    """Each planner's PDMS of the pick among 1, 4 and all proposals (error bars: their CIs), and its
    proposals' mean +- std over proposals."""
    figure, axes = new_figure(1, 7.0)
    ax = axes[0]
    settings = sorted(results.settings(), key=lambda s: list(PLANNERS).index(param(s, "model")))
    bars = [("@1", "selected@1/pdms"), ("@4", "selected@4/pdms"), ("@all", "selected@all/pdms"),
            ("mean of all", "proposals/pdms_mean")]  # fmt: skip
    width = 0.8 / len(bars)
    missing = []
    for b, (label, metric) in enumerate(bars):
        for i, s in enumerate(settings):
            cell = results.cell(s, metric, 100.0)
            if cell.missing:
                missing.append(f"{param(s, 'model')} {label}")
                continue
            spread = results.cell(s, "proposals/pdms_std", 100.0).mean
            low, high = (cell.mean - spread, cell.mean + spread) if label == "mean of all" else cell.band
            error = [[cell.mean - low], [high - cell.mean]]
            ax.bar(i + (b - 1.5) * width, cell.mean, width, yerr=error, capsize=2, color=f"C{b}",
                   label=label if i == 0 else None)  # fmt: skip
    ax.set(xticks=range(len(settings)), xticklabels=[PLANNERS.get(param(s, "model")) for s in settings],
           ylabel="PDMS x 100", title="proposal quality: the pick among the first k, and all proposals")  # fmt: skip
    return finish(figure, axes, path, missing)


def learning_curve(results: GridResults, path: Path) -> Path:
    """FlowR2A's and Hydra-MDP's pick and best proposal (oracle) PDMS against their stage-1 epochs."""
    figure, axes = new_figure(1)
    missing = []
    for model in ("default", "hydra_mdp"):
        settings = [s for s in results.settings() if param(s, "model") == model]
        for metric, what in (("selected@all/pdms", "pick"), ("oracle/pdms", "oracle")):
            missing += curve(axes[0], results, settings, lambda s: float(param(s, "stages.stage1_epochs")),
                             metric, f"{PLANNERS[model]} {what}")  # fmt: skip
    axes[0].set(xlabel="stage-1 epochs", ylabel="PDMS x 100", title="learning curve: the pick and the best proposal")
    return finish(figure, axes, path, missing)
