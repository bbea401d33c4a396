"""The paper's claims, each answered from the run store by a stated rule: `reports/paper/claims.md`.

A claim compares two sides — a metric of one grid setting against a metric of another (or the same) —
scene by scene on the same test scenes (`statistics.paired_difference`), x 100 as the tables print it.
The verdict follows from the difference's 95 % CI alone, never from a judgement:

- `greater` (the paper says side a beats side b): *reproduced* where the CI lies above 0, *contradicted*
  where it lies below 0, *inconclusive* otherwise;
- `equivalent` (the paper says a saturates: a and b are the same within `margin` points): *reproduced*
  where the CI lies inside [-margin, margin], *contradicted* where it lies wholly outside, *inconclusive*
  otherwise;
- *missing* where a side has no run, *no per-scene data* where its runs stored no per-scene metrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.reports.results import GridResults
from flowr2a.reports.statistics import Difference, paired_difference, scenes_for_half_width

KINDS = ("greater", "equivalent")
TARGET_HALF_WIDTH = 1.0  # points: the CI half-width the test split is sized for (the power target)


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
    scene_half_width: float | None = None  # CI half-width over the scenes alone (`scenes_for_half_width`)
    scenes_needed: int | None = None  # test scenes that bring it to TARGET_HALF_WIDTH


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
    if any(c.scenes is None for c in cells) or cells[0].scenes.shape[1] != cells[1].scenes.shape[1]:
        return Answer(claim, "no per-scene data", *means, seeds=seeds)
    a, b = cells[0].scenes, cells[1].scenes
    difference = paired_difference(a, b, seeds_paired=_same_models(sides, settings))
    half, needed = scenes_for_half_width(a, b, TARGET_HALF_WIDTH)
    return Answer(claim, verdict(claim, difference), *means, difference, seeds, a.shape[1], half, needed)


def verdict(claim: Claim, difference: Difference) -> str:
    low, high = difference.low, difference.high
    if claim.kind == "greater":
        return "reproduced" if low > 0 else "contradicted" if high < 0 else "inconclusive"
    if -claim.margin <= low and high <= claim.margin:
        return "reproduced"
    return "contradicted" if low > claim.margin or high < -claim.margin else "inconclusive"


def _setting(results: GridResults, side: Side) -> tuple:
    """The grid setting whose params include the side's (`()` where the grid has none but the seed)."""
    matches = [s for s in results.settings() if all(dict(s).get(k) == v for k, v in side.params.items())]
    if len(matches) != 1:
        raise ValueError(
            f"claim side {side.label!r}: params {side.params} match {len(matches)} settings of grid "
            f"{side.grid!r} ({results.settings()}); a side names exactly one"
        )
    return matches[0]


def _same_models(sides, settings) -> bool:
    """Whether each seed's run on both sides evaluates the same trained model (an inference-only change)."""
    fingerprints = [
        [
            r["training_fingerprint"]
            for p, r in results.records.items()
            if p.params == setting and r is not None
        ]
        for (results, _), setting in zip(sides, settings)
    ]
    return fingerprints[0] == fingerprints[1] and len(fingerprints[0]) > 0


def markdown(answers: list[Answer]) -> str:
    counts = {v: sum(a.verdict == v for a in answers) for v in dict.fromkeys(a.verdict for a in answers)}
    lines = [
        "# The paper's claims, answered",
        "",
        "Each claim compares side a with side b on the same test scenes (PDMS-type scores x 100). "
        "Difference: mean of a - b and its 95 % CI (bootstrap over test scenes, and over seeds: together where "
        "both sides evaluate the same models, independently otherwise); P(a > b): rliable's probability of "
        "improvement over scenes. Verdict rule (`flowr2a/reports/claims.py`): a `greater` claim is reproduced "
        "when the CI lies above 0, contradicted when below 0; an `equivalent` claim (saturation) is reproduced "
        "when the CI lies inside ±margin and contradicted when wholly outside; otherwise inconclusive.",
        "",
        "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ".",
        "",
        "| claim | paper (a vs b) | a | b | ours: a | ours: b | a - b [95 % CI] | P(a > b) | seeds | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ans in answers:
        lines.append("| " + " | ".join(_row(ans)) + " |")
    return "\n".join(lines + power_lines(answers)) + "\n"


def power_lines(answers: list[Answer]) -> list[str]:
    """What the test split can resolve: per answered claim, the CI half-width of its difference over seeds and
    scenes, over the scenes alone, and the test scenes that bring the latter to TARGET_HALF_WIDTH."""
    rows = [a for a in answers if a.difference is not None]
    if not rows:
        return []
    lines = [
        "",
        f"## Power: how many test scenes a {TARGET_HALF_WIDTH:g}-point CI half-width needs",
        "",
        "Half-widths of each difference's 95 % CI: over seeds and scenes (as above), and over the scenes alone "
        "(the seed-averaged per-scene differences); the scenes needed scale the latter as 1 / sqrt(scenes). "
        "Where the first is much wider than the second, the seeds, not the test split, limit the comparison.",
        "",
        "| claim | scenes | half-width, seeds and scenes | half-width, scenes alone | scenes needed |",
        "|---|---|---|---|---|",
    ]
    for a in rows:
        both = (a.difference.high - a.difference.low) / 2
        lines.append(
            f"| {a.claim.text} | {a.scenes} | {both:.1f} | {a.scene_half_width:.1f} | {a.scenes_needed} |"
        )
    return lines


def _row(ans: Answer) -> list[str]:
    c, d = ans.claim, ans.difference
    kind = f" (equivalent within ±{c.margin:g})" if c.kind == "equivalent" else ""
    diff = "-" if d is None else f"{d.mean:+.1f} [{d.low:+.1f}, {d.high:+.1f}]"
    p = "-" if d is None else f"{d.p_improvement:.2f}"
    seeds = f"{ans.seeds[0]} / {ans.seeds[1]}" + (" paired" if d is not None and d.seeds_paired else "")
    return [c.text + kind, c.paper, c.a.label, c.b.label, _number(ans.a), _number(ans.b), diff, p, seeds,
            f"**{ans.verdict}**"]  # fmt: skip


def _number(value: float | None) -> str:
    return "-" if value is None or np.isnan(value) else f"{value:.1f}"
