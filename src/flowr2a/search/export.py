"""A study's results for the report: the best parameters (the Pareto front of a multi-objective search), the
trials table (CSV and Markdown) and Optuna's own plots (matplotlib backend) as PNG."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import optuna
from optuna.trial import TrialState
from optuna.visualization import matplotlib as optuna_plots

from flowr2a.search.definition import SearchDefinition


def best_trials(study: optuna.Study) -> list[dict]:
    return [
        {"number": t.number, "values": t.values, "params": t.params, "run_id": t.user_attrs.get("run_id")}
        for t in study.best_trials
    ]


def trials_table(study: optuna.Study):
    frame = study.trials_dataframe(attrs=("number", "state", "values", "params", "user_attrs", "duration"))
    frame["duration"] = frame["duration"].dt.total_seconds().round(1)
    return frame


def save_plot(draw, path: Path) -> str | None:
    """Optuna's matplotlib plot `draw()` into `path`; None if the study cannot make it yet."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the matplotlib backend is marked experimental
        try:
            axes = draw()
        except (ValueError, RuntimeError) as error:  # e.g. importances with one parameter
            print(f"skipped {path.name}: {error}")
            return None
    figure = (axes.flat[0] if hasattr(axes, "flat") else axes).get_figure()
    figure.set_size_inches(8, 5)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path.name


def export_study(study: optuna.Study, definition: SearchDefinition, out_dir: Path) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    summary = {
        "study": definition.name,
        "objectives": [{"metric": o.metric, "direction": o.direction} for o in definition.objectives],
        "trials": {s.name.lower(): len(study.get_trials(deepcopy=False, states=(s,))) for s in TrialState},
        "best": best_trials(study) if complete else [],
    }
    (out_dir / "best.json").write_text(json.dumps(summary, indent=2))
    frame = trials_table(study)
    frame.to_csv(out_dir / "trials.csv", index=False)
    (out_dir / "trials.md").write_text(frame.to_markdown(index=False, floatfmt=".4f"))
    names = [o.metric for o in definition.objectives]
    plots = {}
    if len(complete) >= 2:
        if definition.multi_objective:
            plots["pareto"] = save_plot(
                lambda: optuna_plots.plot_pareto_front(study, target_names=names),
                out_dir / "pareto_front.png",
            )
        else:
            plots["history"] = save_plot(
                lambda: optuna_plots.plot_optimization_history(study, target_name=names[0]),
                out_dir / "optimization_history.png",
            )
            plots["slice"] = save_plot(lambda: optuna_plots.plot_slice(study), out_dir / "slice.png")
        plots["importances"] = save_plot(
            lambda: optuna_plots.plot_param_importances(study, target=lambda t: t.values[0],
                                                       target_name=names[0]),
            out_dir / "param_importances.png",
        )  # fmt: skip
    summary["plots"] = {k: v for k, v in plots.items() if v}
    (out_dir / "best.json").write_text(json.dumps(summary, indent=2))
    return summary
