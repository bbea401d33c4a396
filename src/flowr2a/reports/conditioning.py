"""The conditioning-fidelity report: requested versus achieved value of each reward (a calibration figure and
a slope / R² table), from `flowr2a.evaluation.conditioning` records, with 95 % CIs over scenes.

The slope is that of the achieved-versus-requested line through the mean over scenes and proposals at
each requested value: 1 is perfect calibration (the units are the condition's), 0 a decoder that ignores
the reward. R² is the share of the proposals' achieved-value variance that the requested value explains.
The CIs of the slope and of each achieved mean are over the test scenes of the one model (t intervals,
`flowr2a.reports.statistics.cell_interval` of one seed): the slope is linear in the per-value means, so it is
the mean over scenes of each scene's own slope (its achieved values weighted by `slope_weights`), and each
scene keeps all its requested values.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flowr2a.evaluation.conditioning import FidelityRecords, Point
from flowr2a.reports.figures import new_figure
from flowr2a.reports.statistics import cell_interval

PANELS_PER_ROW = 5


@dataclass(frozen=True)
class Calibration:
    """One reward at one t_init: requested values, achieved means (and 95 % CI), the line's slope."""

    reward: str
    t_init: float
    requested: tuple[float, ...]  # in the condition's units (an array's mean)
    labels: tuple[str, ...]  # how each requested value reads ("0.5", "from 2 s", "none")
    achieved: tuple[float, ...]
    achieved_ci: tuple[tuple[float, float], ...]
    pdms: tuple[float, ...]  # the proposals' mean PDM score at each requested value
    ep: tuple[float, ...]  # and their mean EP (not safety-masked: how far they go)
    slope: float
    slope_ci: tuple[float, float]
    r2: float


def calibrations(records: FidelityRecords) -> list[Calibration]:
    groups: dict[tuple[str, float], list[int]] = {}
    for i, point in enumerate(records.points):
        groups.setdefault((point.reward, point.t_init), []).append(i)
    return [_calibration(records, reward, t, sorted(rows, key=lambda i: records.points[i].requested))
            for (reward, t), rows in groups.items()]  # fmt: skip


def _calibration(records: FidelityRecords, reward: str, t_init: float, rows: list[int]) -> Calibration:
    x = np.array([records.points[i].requested for i in rows])  # (V,)
    per_scene = records.achieved[rows].mean(axis=2).T  # (S, V): each scene's mean over its proposals
    means = per_scene.mean(axis=0)
    value_cis = [scene_interval(per_scene[:, v]) for v in range(len(x))]
    slope, slope_ci = (float("nan"), (float("nan"),) * 2)
    if len(x) > 1:
        scene_slopes = per_scene @ slope_weights(x)  # (S,): the least-squares slope of each scene
        slope, slope_ci = float(scene_slopes.mean()), scene_interval(scene_slopes)
    proposals = records.achieved[rows]  # (V, S, N)
    requested = np.broadcast_to(x[:, None, None], proposals.shape)
    r2 = np.corrcoef(requested.ravel(), proposals.ravel())[0, 1] ** 2 if proposals.std() > 0 else 0.0
    return Calibration(
        reward, t_init, tuple(x.tolist()), tuple(records.points[i].label for i in rows), tuple(means.tolist()),
        tuple(value_cis),
        tuple(records.outcomes["pdm_score"][rows].mean(axis=(1, 2)).tolist()),
        tuple(records.outcomes["ep"][rows].mean(axis=(1, 2)).tolist()),
        slope, slope_ci, float(r2),
    )  # fmt: skip


def slope_weights(x: np.ndarray) -> np.ndarray:
    """(V,) weights w with w @ y = the least-squares slope of y against x (w = (x - mean x) / sum (x - mean x)^2)."""
    centred = x - x.mean()
    return centred / np.sum(centred**2)


def scene_interval(values: np.ndarray) -> tuple[float, float]:
    """95 % CI of the mean of per-scene values (S,) of one model."""
    if len(values) < 2:
        return float("nan"), float("nan")
    interval = cell_interval(np.asarray(values, dtype=np.float64)[None, :])  # one seed: scenes only
    return interval.low, interval.high


def calibration_table(rows: list[Calibration], title: str) -> str:
    lines = [
        f"**{title}**",
        "",
        "| reward | t_init | requested -> achieved (mean over scenes and proposals; arrays: mean of entries) | "
        "slope [95 % CI] | R² | "
        "proposals' PDMS, EP (lowest -> highest requested) |",
        "|---|---|---|---|---|---|",
    ]
    for c in rows:
        pairs = ", ".join(f"{label} -> {a:.3f}" for label, a in zip(c.labels, c.achieved))
        lines.append(
            f"| {c.reward} | {c.t_init:g} | {pairs} | {c.slope:.3f} [{c.slope_ci[0]:.3f}, {c.slope_ci[1]:.3f}] "
            f"| {c.r2:.3f} | {c.pdms[0]:.3f} -> {c.pdms[-1]:.3f}, {c.ep[0]:.3f} -> {c.ep[-1]:.3f} |"
        )
    return "\n".join(lines) + "\n"


def condition_use_line(use: dict[str, float]) -> str:
    if not use:
        return ""
    return (f"\nFlow loss (1 - t clipped at conditioning.loss_min_denominator) of the same scenes' (a, r) draws "
            f"given every reward {use['flow_given_r']:.4f}, given none "
            f"{use['flow_null_r']:.4f}: the condition explains {100 * use['condition_gain']:.1f} % of it.\n")  # fmt: skip


def calibration_figure(rows: list[Calibration], path: Path, title: str) -> Path:
    """One panel per reward: achieved against requested, a line per t_init with its 95 % CI band, and the
    diagonal of perfect calibration."""
    rewards = list(dict.fromkeys(c.reward for c in rows))
    figure, axes = new_figure(len(rewards), width=3.2, height=3.0, per_row=PANELS_PER_ROW)
    for ax, reward in zip(axes, rewards):
        for c in (c for c in rows if c.reward == reward):
            low, high = np.array(c.achieved_ci).T
            (line,) = ax.plot(c.requested, c.achieved, marker="o", label=f"t_init {c.t_init:g}")
            ax.fill_between(c.requested, low, high, color=line.get_color(), alpha=0.25)
        span = [min(c.requested[0] for c in rows if c.reward == reward),
                max(c.requested[-1] for c in rows if c.reward == reward)]  # fmt: skip
        ax.plot(span, span, color="grey", linestyle=":", label="calibrated")
        ax.set(title=reward, xlabel="requested", ylabel="achieved")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    figure.suptitle(title, fontsize=9)
    figure.savefig(path)
    return path


def write_report(records: FidelityRecords, directory: Path, name: str, about: str) -> list[Path]:
    """`<name>.md` (the table), `<name>.png` (the figure) and `<name>.npz` (the per-scene records)."""
    directory.mkdir(parents=True, exist_ok=True)
    rows = calibrations(records)
    scenes, proposals = records.achieved.shape[1:]
    title = f"Conditioning fidelity, {records.variant}: {scenes} scenes x {proposals} proposals per point; {about}"
    md = directory / f"{name}.md"
    md.write_text(calibration_table(rows, title) + condition_use_line(records.condition_use))
    png = calibration_figure(rows, directory / f"{name}.png", title)
    npz = directory / f"{name}.npz"
    np.savez_compressed(
        npz, achieved=records.achieved.astype(np.float32),
        **{f"outcome_{k}": v.astype(np.float32) for k, v in records.outcomes.items()},
        points=json.dumps([vars(p) for p in records.points]), variant=records.variant, about=about,
        condition_use=json.dumps(records.condition_use),
    )  # fmt: skip
    return [md, png, npz]


def read_records(path: Path) -> FidelityRecords:
    with np.load(path) as data:
        points = [Point(**p) for p in json.loads(str(data["points"]))]
        outcomes = {
            k.removeprefix("outcome_"): data[k].astype(np.float64)
            for k in data.files
            if k.startswith("outcome_")
        }
        use = json.loads(str(data["condition_use"])) if "condition_use" in data.files else {}
        return FidelityRecords(
            str(data["variant"]), points, data["achieved"].astype(np.float64), outcomes, use
        )


def scenes_in(path: Path) -> int:
    """How many scenes an existing report's records hold (0 if there is none)."""
    if not path.is_file():
        return 0
    with np.load(path) as data:
        return int(data["achieved"].shape[1])


def comparison_table(reports: dict[str, FidelityRecords], t_init: float) -> str:
    """Several models side by side at one t_init: each reward's slope [95 % CI] per model (a column per
    report), and the mean slope over the rewards every model swept."""
    slopes = {name: {c.reward: c for c in calibrations(records) if c.t_init == t_init}
              for name, records in reports.items()}  # fmt: skip
    rewards = [
        r
        for r in dict.fromkeys(r for per in slopes.values() for r in per)
        if all(r in per for per in slopes.values())
    ]
    lines = [f"**Conditioning fidelity: slope of achieved on requested [95 % CI], t_init = {t_init:g}**", "",
             "| reward | " + " | ".join(slopes) + " |", "|---" * (len(slopes) + 1) + "|"]  # fmt: skip
    for reward in rewards:
        cells = [f"{per[reward].slope:.3f} [{per[reward].slope_ci[0]:.3f}, {per[reward].slope_ci[1]:.3f}]"
                 for per in slopes.values()]  # fmt: skip
        lines.append(f"| {reward} | " + " | ".join(cells) + " |")
    means = [np.nanmean([per[r].slope for r in rewards]) for per in slopes.values()]
    lines.append("| mean | " + " | ".join(f"{m:.3f}" for m in means) + " |")
    gains = [records.condition_use.get("condition_gain") for records in reports.values()]
    if any(g is not None for g in gains):
        cells = ["-" if g is None else f"{100 * g:.1f} %" for g in gains]
        lines.append("| flow loss explained by r | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> None:
    """python -m flowr2a.reports.conditioning <out.md> <t_init> <a.npz> <b.npz> ...: the models side by side."""
    if len(argv) < 3:
        raise SystemExit("usage: python -m flowr2a.reports.conditioning <out.md> <t_init> <report.npz> ...")
    out, t_init, paths = Path(argv[0]), float(argv[1]), [Path(p) for p in argv[2:]]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise SystemExit(f"no such report: {missing}")
    out.write_text(comparison_table({p.stem: read_records(p) for p in paths}, t_init))
    print(out)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
