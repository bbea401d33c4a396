# ruff: noqa: RUF001  (σ and ρ are the report's symbols)
"""The paper's claims, each answered from the run store by a stated rule: `reports/paper/claims.md`.

A claim compares two sides — a metric of one grid setting against a metric of another (or the same) — on
the same test scenes, x 100 as the tables print it, with the trained model (the seed) as the unit
(`statistics`). Where both sides ran the same seed list the verdict uses the seed-paired interval (seed i's
two runs share every random draw the seed sets, so their difference is one observation), the independent
interval printed beside it; otherwise the independent one. The verdict follows from that 95 % CI alone:

- `greater` (the paper says side a beats side b): *reproduced* where the CI lies above 0, *contradicted*
  where it lies below 0, *inconclusive* otherwise;
- `equivalent` (the paper says a saturates: a and b are the same within `margin` points): *reproduced*
  where the CI lies inside [-margin, margin], *contradicted* where it lies wholly outside, *inconclusive*
  otherwise;
- *missing* where a side has no run, *no per-scene data* where its runs stored no per-scene metrics.

Each verdict is also a test at the 5 % level (the CI excludes 0, or lies inside the margin, exactly when its
p-value is below 0.05; `p_value`), and the *Holm* column adjusts those p-values over the family of every
claim answered here, so that the chance of any false reproduced-or-contradicted among them stays at 5 %.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from flowr2a.reports.power import MAX_SEEDS, SCENE_LADDER, Components, Plan, Prices, components_of, plan
from flowr2a.reports.provenance import Provenance, provenance_of
from flowr2a.reports.results import Cell, GridResults, cost_value, distinct
from flowr2a.reports.statistics import CONFIDENCE, Difference, Interval, difference, holm
from flowr2a.reports.tables import ONE_SEED

KINDS = ("greater", "equivalent")
HALF_WIDTHS = (1.0, 2.0)  # points: the CI half-widths the power plan prices (the targets)
ALPHA = 1 - CONFIDENCE


@dataclass(frozen=True)
class Side:
    grid: str
    params: dict[str, str]  # the grid setting (its swept keys but the seed); {} for a grid of one setting
    metric: str
    label: str


@dataclass(frozen=True)
class Claim:
    text: str
    paper: str  # the paper's own numbers for a and b, as it prints them
    a: Side
    b: Side
    kind: str = "greater"
    margin: float = 1.0  # points (x 100) of an `equivalent` claim

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.text!r}: kind {self.kind!r}; allowed: {KINDS}")


def pdms(grid: str, label: str, metric: str = "selected@all/pdms", **params: str) -> Side:
    return Side(grid, params, metric, label)


PER_TIMESTEP_1 = pdms("table4", "per-timestep (1)", cell="reward_per_timestep")
CLAIMS = (
    Claim("Table 4a: per-timestep rewards beat sub-rewards (single proposal)", "89.4 vs 86.7",
          PER_TIMESTEP_1, pdms("table4", "sub-rewards (1)", cell="reward_sub_rewards")),
    Claim("Table 4a: sub-rewards beat the score alone (single proposal)", "86.7 vs 84.5",
          pdms("table4", "sub-rewards (1)", cell="reward_sub_rewards"),
          pdms("table4", "score-only (1)", cell="reward_score_only")),
    Claim("Table 4b: reward noise sigma 0.05 beats 0.02 (single proposal)", "89.4 vs 87.3",
          PER_TIMESTEP_1, pdms("table4", "sigma 0.02 (1)", cell="sigma_002")),
    Claim("Table 4b: reward noise sigma 0.02 beats none (single proposal)", "87.3 vs 84.8",
          pdms("table4", "sigma 0.02 (1)", cell="sigma_002"), pdms("table4", "sigma 0 (1)", cell="sigma_0")),
    Claim("Table 1: FlowR2A (60 proposals) beats the scoring planner Hydra-MDP", "92.8 vs 86.5",
          pdms("table1", "FlowR2A (60)", model="default"), pdms("table1", "Hydra-MDP", model="hydra_mdp")),
    Claim("Table 1: single-proposal FlowR2A beats Transfuser", "90.0 vs 84.0",
          PER_TIMESTEP_1, pdms("table1", "Transfuser", model="transfuser")),
    Claim("Table 3: FlowR2A's proposals are on-distribution: their mean PDMS beats iPad's", "89.4 vs 77.9",
          pdms("proposal_quality", "FlowR2A mean of 64", "proposals/pdms_mean", model="default"),
          pdms("proposal_quality", "iPad mean of 64", "proposals/pdms_mean", model="ipad")),
    Claim("Table 3: ... and DiffusionDrive's", "89.4 vs 60.3",
          pdms("proposal_quality", "FlowR2A mean of 64", "proposals/pdms_mean", model="default"),
          pdms("proposal_quality", "DiffusionDrive mean of 20", "proposals/pdms_mean", model="diffusiondrive")),
    Claim("Table 3: within 4 proposals FlowR2A beats iPad's pick of 64", "91.8 vs 91.5",
          pdms("proposal_quality", "FlowR2A @4", "selected@4/pdms", model="default"),
          pdms("proposal_quality", "iPad @64", model="ipad")),
    Claim("Mode selector: more proposals raise EP (60 vs 1 scored)", "EP 90 vs 84",
          pdms("selector", "EP @60", "selected@all/ep_v1"), pdms("selector", "EP @1", "selected@1/ep_v1")),
    Claim("Mode selector: ... while safety saturates (NC, 60 vs 1 scored)", "saturated",
          pdms("selector", "NC @60", "selected@all/nc_v1"), pdms("selector", "NC @1", "selected@1/nc_v1"),
          kind="equivalent"),
    Claim("CFG is essential: w = 5 beats no guidance (single proposal)", "figure",
          pdms("cfg", "w=5", **{"sampling.cfg_scale": "5.0"}), pdms("cfg", "w=0", **{"sampling.cfg_scale": "0.0"})),
    Claim("CFG saturates near w = 5: w = 10 is no better (single proposal)", "figure",
          pdms("cfg", "w=10", **{"sampling.cfg_scale": "10.0"}), pdms("cfg", "w=5", **{"sampling.cfg_scale": "5.0"}),
          kind="equivalent"),
    Claim("Naive high-reward conditioning degrades: score-only, target 0.5 beats target 1.0", "figure",
          pdms("reward_target", "score-only s=0.5", cell="reward_score_only", **{"sampling.s_min": "0.5"}),
          pdms("reward_target", "score-only s=1.0", cell="reward_score_only", **{"sampling.s_min": "1.0"})),
    Claim("With per-timestep rewards and noise a high target helps: target 1.0 beats 0.5", "figure",
          pdms("reward_target", "per-timestep s=1.0", cell="reward_per_timestep", **{"sampling.s_min": "1.0"}),
          pdms("reward_target", "per-timestep s=0.5", cell="reward_per_timestep", **{"sampling.s_min": "0.5"})),
    Claim("Anchored sampling, t_init in [0.5, 0.9], beats sampling from noise (60 proposals)", "method",
          pdms("table1", "anchored", model="default"), pdms("anchoring", "from noise (t_init = 0)")),
)  # fmt: skip


@dataclass(frozen=True)
class Answer:
    claim: Claim
    verdict: str
    a: float | None = None  # side means, x 100
    b: float | None = None
    difference: Difference | None = None
    seeds: tuple[int, int] = (0, 0)  # seeds found per side
    scenes: int = 0  # test scenes compared
    same_models: bool = False  # both sides evaluate the same trained models (an inference-only change)
    p_value: float | None = None  # of the verdict's test (`p_value`)
    holm: str | None = None  # the verdict after Holm's adjustment over the claims answered (`with_holm`)
    holm_p_value: float | None = None
    provenance: Provenance | None = None
    components: Components | None = None  # of the design the verdict uses (the power plan's input)
    prices: Prices | None = None
    # the runs that trained both sides' models (whose checkpoints a plan reuses)
    trainings: tuple[dict, ...] = ()


def claim_grids() -> tuple[str, ...]:
    return tuple(dict.fromkeys(g for c in CLAIMS for g in (c.a.grid, c.b.grid)))


def answer(claim: Claim, results_of) -> Answer:
    """The claim's verdict from the grids' results (`results_of(grid) -> GridResults`)."""
    sides = [(results_of(side.grid), side) for side in (claim.a, claim.b)]
    settings = [_setting(results, side) for results, side in sides]
    cells = [results.cell(setting, side.metric, 100.0) for setting, (results, side) in zip(settings, sides)]
    seeds = (len(cells[0].values), len(cells[1].values))
    if any(c.missing for c in cells):
        return Answer(claim, "missing", seeds=seeds)
    means = (cells[0].mean, cells[1].mean)
    if any(c.scenes is None for c in cells):
        return Answer(claim, "no per-scene data", *means, seeds=seeds)
    if len({test_split_of(r, c.scenes.shape[1]) for c in cells for r in c.runs}) > 1:
        return Answer(claim, "different test scenes", *means, seeds=seeds)
    a, b = cells[0].scenes, cells[1].scenes
    paired = cells[0].seeds == cells[1].seeds and len(cells[0].seeds) > 1
    found = difference(a, b, seeds_paired=paired)
    same = _same_models(cells)
    trainings = distinct(cells[0].trainings + cells[1].trainings)
    runs = distinct(cells[0].runs + cells[1].runs + trainings)
    return Answer(
        claim, verdict(claim, found.interval), *means, found, seeds, a.shape[1], same,
        p_value(claim, found.interval), provenance=provenance_of(runs), components=components_of(a, b, paired),
        prices=prices_of(cells, sides, same), trainings=trainings,
    )  # fmt: skip


def test_split_of(record: dict, scenes: int) -> str:
    """What makes a run's test scenes: the world, its seed, the split evaluated and how many scenes (two
    sides compared scene by scene must have read the same)."""
    config = record.get("config") or {}
    world, data, evaluation = (config.get(k) or {} for k in ("world", "data", "evaluation"))
    return json.dumps([world, data.get("seed"), evaluation.get("split", "test"), scenes], sort_keys=True)


def verdict(claim: Claim, interval: Interval) -> str:
    low, high = interval.low, interval.high
    if claim.kind == "greater":
        return "reproduced" if low > 0 else "contradicted" if high < 0 else "inconclusive"
    if -claim.margin <= low and high <= claim.margin:
        return "reproduced"
    return "contradicted" if low > claim.margin or high < -claim.margin else "inconclusive"


def p_value(claim: Claim, interval: Interval) -> float:
    """The two-sided p-value of the verdict's test, below 0.05 exactly when the 95 % CI decides: for a
    `greater` claim the t test of a - b = 0; for an `equivalent` one the smaller of two one-sided pairs,
    lying inside the margin (TOST) or wholly outside it, each doubled to match the two-sided CI."""
    if claim.kind == "greater":
        return min(1.0, 2 * min(interval.p_above(0.0), interval.p_below(0.0)))
    m = claim.margin
    inside = max(interval.p_above(-m), interval.p_below(m))
    outside = min(interval.p_above(m), interval.p_below(-m))
    return min(1.0, 2 * min(inside, outside))


def with_holm(answers: list[Answer]) -> list[Answer]:
    """The answers with their Holm-adjusted p-values and verdicts, the family being every claim answered
    with data."""
    tested = [i for i, a in enumerate(answers) if a.p_value is not None]
    adjusted = dict(zip(tested, holm([answers[i].p_value for i in tested])))
    return [
        a if i not in adjusted else
        replace(a, holm=a.verdict if adjusted[i] < ALPHA else "inconclusive", holm_p_value=adjusted[i])
        for i, a in enumerate(answers)
    ]  # fmt: skip


def _setting(results: GridResults, side: Side) -> tuple:
    """The grid setting whose params include the side's (`()` where the grid has none but the seed)."""
    matches = [s for s in results.settings() if all(dict(s).get(k) == v for k, v in side.params.items())]
    if len(matches) != 1:
        raise ValueError(
            f"claim side {side.label!r}: params {side.params} match {len(matches)} settings of grid "
            f"{side.grid!r} ({results.settings()}); a side names exactly one"
        )
    return matches[0]


def _same_models(cells: list[Cell]) -> bool:
    """Whether each seed's run on both sides evaluates the same trained model (an inference-only change)."""
    models = [[r["training_fingerprint"] for r in cell.runs] for cell in cells]
    return models[0] == models[1] and len(models[0]) > 0


def prices_of(cells: list[Cell], sides, same_models: bool) -> Prices:
    """What one more seed of the claim costs, from its runs: the median training seconds of each side's
    model (one model where the sides share it) and the median evaluation seconds per test scene of each
    (once where both sides read the same runs, two metrics of one evaluation)."""
    trainings, evaluations = [], []
    for cell, (results, _) in zip(cells, sides):
        trainings.append(_median([cost_value(r, "cost/training_seconds", results.runs) for r in cell.runs]))
        seconds = _median([cost_value(r, "cost/evaluation_seconds", results.runs) for r in cell.runs])
        evaluations.append(seconds / cell.scenes.shape[1])
    same_runs = [r["run_id"] for r in cells[0].runs] == [r["run_id"] for r in cells[1].runs]
    training = trainings[0] if same_models else sum(trainings)
    return Prices(training, evaluations[0] if same_runs else sum(evaluations))


def _median(values) -> float:
    values = [float(v) for v in values if v is not None]
    return float(np.median(values)) if values else 0.0


def checkpoints_here(answer_: Answer) -> bool:
    """Whether every model the claim's runs evaluated still has its checkpoint on this machine (its record's
    path, as the run store holds it), so that a plan re-evaluates them instead of training them again."""
    paths = [((r.get("training") or {}).get("checkpoint")) for r in answer_.trainings]
    return bool(paths) and all(p and Path(p).is_file() for p in paths)


# ---------------------------------------------------------------------------------------------- claims.md
def markdown(answers: list[Answer]) -> str:
    answers = with_holm(answers)
    lines = [
        "# The paper's claims, answered",
        "",
        "Each claim compares side a with side b on the same test scenes (PDMS-type scores x 100), the trained "
        "model (the seed) being the unit: `flowr2a/reports/statistics.py` and `claims.py` hold the method.",
        "",
        "- **a - b [95 % CI]**: the mean difference in points and its t interval (its degrees of freedom in "
        "brackets). **design**: *paired* where both sides ran the same seed list, the per-seed differences "
        "being the unit (seed i's two runs share every random draw the seed sets, and are the same trained "
        "model where the change is inference-only, so the differences are independent across seeds whatever "
        "the two sides' correlation); *independent* otherwise. The verdict uses the design's interval; a "
        "paired claim also shows the independent interval, and ρ, the correlation of the two sides' seed x "
        "scene residuals (what pairing cancels).",
        "- **P(a > b), ties**: the chance that side a scores higher than side b on a random test scene, ties "
        "counted half (each seed against its own pair where paired: does the change help this model?; every "
        "seed against every seed otherwise: rliable's probability of improvement, the scenes as tasks), and "
        "the share of compared cells with equal scores. Many ties (zero-inflated scores) pull P(a > b) towards "
        "0.5 whatever the mean difference: it is not an effect size, the difference is.",
        "- **verdict**: a `greater` claim is reproduced when the CI lies above 0 and contradicted when below; "
        "an `equivalent` claim (saturation) is reproduced when the CI lies inside ±margin and contradicted when "
        "wholly outside; otherwise inconclusive. **Holm**: the same verdicts after Holm's adjustment of their "
        "p-values over the family of every claim answered here (the chance of any false reproduced or "
        "contradicted verdict among them stays at 5 %).",
        "- **runs**: the runs' git revisions and how many ran from a working tree with uncommitted changes "
        "(`evidence/README.md` lists each run's). **p**: the verdict's test (below 0.05 exactly when the CI "
        f"decides); **Holm p**: adjusted over the family. {ONE_SEED}: a side has one seed, so the interval holds "
        "that one model fixed (it covers that model against the other side, not another training of it).",
        "",
        "Verdicts: "
        + verdict_counts(a.verdict for a in answers)
        + "; after Holm's adjustment: "
        + verdict_counts(a.holm or a.verdict for a in answers)
        + ".",
        "",
        "| claim | paper (a vs b) | ours: a | ours: b | a - b [95 % CI] | design | independent CI, ρ "
        "| P(a > b), ties | seeds | runs | p | verdict | Holm p | Holm |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(_row(ans)) + " |" for ans in answers]
    return "\n".join(lines + power_lines(answers)) + "\n"


def verdict_counts(verdicts) -> str:
    verdicts = list(verdicts)
    return ", ".join(f"{verdicts.count(v)} {v}" for v in dict.fromkeys(verdicts))


def _row(ans: Answer) -> list[str]:
    c, d = ans.claim, ans.difference
    kind = f" (equivalent within ±{c.margin:g})" if c.kind == "equivalent" else ""
    sides = [f"{c.a.label}: {_number(ans.a)}", f"{c.b.label}: {_number(ans.b)}"]
    cells = ["-"] * 4
    if d is not None:
        other = f"{_ci(d.independent)}, ρ {d.correlation:+.2f}" if d.seeds_paired else "-"
        one_seed = "" if d.interval.seeds_vary else f" {ONE_SEED}"
        cells = [f"{_ci(d.interval)} ({_df(d.interval.df)} df){one_seed}", design_name(ans), other,
                 f"{d.p_improvement:.2f}, {d.ties:.0%}"]  # fmt: skip
    runs = "-" if ans.provenance is None else ans.provenance.text
    seeds = f"{ans.seeds[0]} / {ans.seeds[1]}"
    p, holm_p = (_p(v) for v in (ans.p_value, ans.holm_p_value))
    return [
        c.text + kind,
        c.paper,
        *sides,
        *cells,
        seeds,
        runs,
        p,
        f"**{ans.verdict}**",
        holm_p,
        ans.holm or "-",
    ]


def _p(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}" if value >= 0.001 else f"{value:.0e}"


def design_name(ans: Answer) -> str:
    if ans.difference is None or not ans.difference.seeds_paired:
        return "independent"
    return "paired, same models" if ans.same_models else "paired, same seeds"


def _ci(interval: Interval) -> str:
    return f"{interval.mean:+.1f} [{interval.low:+.1f}, {interval.high:+.1f}]"


def _df(df: float) -> str:
    return "∞" if not np.isfinite(df) else f"{df:.1f}" if df < 100 else f"{df:.0f}"


def _number(value: float | None) -> str:
    return "-" if value is None or np.isnan(value) else f"{value:.1f}"


# ------------------------------------------------------------------------------------------- power plan
def power_lines(answers: list[Answer], half_widths=HALF_WIDTHS, local_checkpoints: bool = False) -> list[str]:
    """The power plan of every answered claim (`power`): its variance components, today's half-width, and
    the seeds x test scenes (and seconds) each target half-width needs."""
    rows = [a for a in answers if a.difference is not None]
    if not rows:
        return []
    ladder = ", ".join(f"{s:,}" for s in SCENE_LADDER)
    lines = [
        "",
        "## Power: the seeds and test scenes each claim needs",
        "",
        "Variance components (points, as standard deviations) of each comparison as its verdict's design "
        "estimates them (two-way random effects, seed x scene): for a paired one, those of the per-seed "
        "differences; for an independent one, side a / side b for the seed and residual terms. More test "
        "scenes shrink the scene and residual terms only; the seed term shrinks with seeds alone. For each "
        "target half-width: the cheapest seeds per side x test scenes whose 95 % CI would reach it with every "
        f"mean square at its expectation (`flowr2a/reports/power.py`; test splits of {ladder} scenes), priced "
        "in task seconds from the recorded runs: the new trainings, and the evaluations of every seed on a "
        "new split size, the existing seeds' models trained again (as on a fresh clone, which has no "
        "checkpoint; `study.py paper --plan` re-evaluates the ones whose checkpoints it finds). Labeling a "
        "new test split is not counted. The plan takes the components as measured; σ_seed comes from the "
        "pilot's seeds alone (2 degrees of freedom with 3 seeds), and the seeds a plan needs scale with "
        "σ_seed², so its CI shows how far the plan may be off.",
        "",
        "| claim | design | σ_seed [95 % CI] | σ_scene | σ_res | now: seeds x scenes, ±half-width | "
        + " | ".join(f"±{h:g}: seeds x scenes, cost" for h in half_widths)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * len(half_widths),
    ]
    lines += ["| " + " | ".join(plan_row(a, half_widths, local_checkpoints)) + " |" for a in rows]
    return lines


def plan_row(a: Answer, half_widths=HALF_WIDTHS, local_checkpoints: bool = False) -> list[str]:
    """One claim's components and plans; `local_checkpoints`: a new split size re-evaluates the existing
    seeds' models where their checkpoints are on this machine (else, as on a fresh clone, retrains them)."""
    comp, seeds, scenes = a.components, min(a.seeds), a.scenes
    now = f"{seeds} x {scenes:,}, ±{a.difference.interval.half_width:.1f}"
    if comp is None:
        return [
            a.claim.text,
            design_name(a),
            "-",
            "-",
            "-",
            now,
            *["a side has one seed: no seed term"] * len(half_widths),
        ]
    here = local_checkpoints and checkpoints_here(a)
    plans = [plan(comp, h, a.prices, seeds, scenes, here) for h in half_widths]
    seed = " / ".join(f"{np.sqrt(v):.1f} [{np.sqrt(lo):.1f}, {np.sqrt(hi):.1f}]"
                      for v, (lo, hi) in zip(comp.seed, comp.seed_intervals))  # fmt: skip
    return [a.claim.text, "paired" if comp.paired else "independent", seed, f"{np.sqrt(comp.scene):.1f}",
            " / ".join(f"{np.sqrt(v):.1f}" for v in comp.residual), now, *map(_plan_text, plans)]  # fmt: skip


def _plan_text(p: Plan) -> str:
    if p.seeds is None:
        return f"not within {MAX_SEEDS:,} seeds"
    return f"{p.seeds} x {p.scenes:,}: {_hours(p.seconds)} ({_hours(p.training_seconds)} training)"


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 360 else f"{seconds / 60:.0f} min"
