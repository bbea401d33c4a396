"""The report's intervals earn their place by simulation: (seeds, scenes) matrices drawn from the two-way
random-effects model with the variance components measured on the committed evidence (and a
seed-dominated and a scene-dominated corner), the 95 % intervals must cover the true value in 93-97 % of
draws at 3, 5 and 10 seeds; a normal-quantile interval, which ignores how few seeds there are, must not.
The ANOVA itself is checked against statsmodels (OLS sums of squares and REML variance components)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from scipy import stats

from flowr2a.reports.statistics import (
    cell_interval,
    difference,
    holm,
    improvement_shares,
    independent_interval,
    paired_interval,
)
from flowr2a.reports.variance_components import two_way

SCENES = 200
DRAWS = 4000  # per setting: the coverage's Monte Carlo standard error is 0.35 points
SEEDS = (3, 5, 10)
# (sigma_seed, sigma_scene, sigma_residual) in PDMS points, measured on the committed evidence
# (reports/paper/evidence, 3 seeds x 200 test scenes, `variance_components.two_way`), and two corners.
CELLS = {
    "Table 4 per-timestep (1)": (4.58, 20.74, 25.03),
    "Table 4 sigma 0.02 (1)": (5.32, 19.70, 26.30),
    "Table 1 FlowR2A (60)": (1.67, 20.29, 14.66),
    "Table 1 Hydra-MDP": (0.56, 24.01, 8.08),
    "seed-dominated": (5.0, 1.0, 2.0),
    "scene-dominated": (0.2, 20.0, 25.0),
}
# The per-seed differences a_i - b_i of seed-paired claims, measured the same way.
PAIRED_DIFFERENCES = {
    "per-timestep - sigma 0.02": (1.46, 5.37, 14.61),
    "sub-rewards - score-only": (4.72, 12.38, 29.13),
    "FlowR2A (60) - Hydra-MDP": (0.64, 19.24, 16.13),
    "seed-dominated": (5.0, 1.0, 2.0),
    "scene-dominated": (0.2, 20.0, 25.0),
}
# Independent sides (their own seeds) on the same scenes, whose scene effects correlate (measured 0.5-0.9).
INDEPENDENT = {
    "Table 4 per-timestep vs score-only": ((4.58, 20.74, 25.03), (1.88, 21.07, 29.08)),
    "Table 1 FlowR2A vs Hydra-MDP": ((1.67, 20.29, 14.66), (0.56, 24.01, 8.08)),
    "seed-dominated": ((5.0, 1.0, 2.0), (5.0, 1.0, 2.0)),
    "scene-dominated": ((0.2, 20.0, 25.0), (0.2, 20.0, 25.0)),
}
SCENE_CORRELATION = 0.7


def draw(rng, components, seeds, scene_effects=None):
    """(DRAWS, seeds, SCENES) matrices of y = a_i + b_j + e_ij (true mean 0)."""
    sigma_seed, sigma_scene, sigma_residual = components
    if scene_effects is None:
        scene_effects = rng.standard_normal((DRAWS, 1, SCENES))
    return (
        sigma_seed * rng.standard_normal((DRAWS, seeds, 1))
        + sigma_scene * scene_effects
        + sigma_residual * rng.standard_normal((DRAWS, seeds, SCENES))
    )


def coverage(interval, truth=0.0) -> float:
    return float(np.mean((interval.low <= truth) & (truth <= interval.high)))


def normal_quantile_coverage(interval, truth=0.0) -> float:
    """What the same standard error covers with 1.96 in place of the t quantile (a broken interval)."""
    return float(np.mean(np.abs(interval.mean - truth) <= 1.959964 * interval.standard_error))


def rng_for(kind: str, name: str, seeds) -> np.random.Generator:
    """One stream per setting and seed count (the name's CRC: two names never share a stream by length)."""
    return np.random.default_rng([zlib.crc32(f"{kind} {name}".encode()), *np.atleast_1d(seeds)])


def simulated(kind: str, name: str, seeds: int | tuple[int, int]):
    """(the interval of one setting's DRAWS draws, the value it should cover): a cell, a seed-paired
    difference whose per-seed differences have the setting's components, or two independent sets of
    models (`seeds` per side, or a (seeds of a, seeds of b) pair) whose scene effects correlate."""
    rng = rng_for(kind, name, seeds)
    if kind == "cell":
        return cell_interval(draw(rng, CELLS[name], seeds)), 0.0
    if kind == "paired":
        b = draw(rng, CELLS["Table 4 per-timestep (1)"], seeds)
        return paired_interval(b + 1.5 + draw(rng, PAIRED_DIFFERENCES[name], seeds), b), 1.5
    seeds_a, seeds_b = (seeds, seeds) if isinstance(seeds, int) else seeds
    shared, own = rng.standard_normal((DRAWS, 1, SCENES)), rng.standard_normal((DRAWS, 1, SCENES))
    correlated = SCENE_CORRELATION * shared + np.sqrt(1 - SCENE_CORRELATION**2) * own
    a = draw(rng, INDEPENDENT[name][0], seeds_a, shared)
    return independent_interval(a - 2.0, draw(rng, INDEPENDENT[name][1], seeds_b, correlated)), -2.0


SETTINGS = [("cell", n) for n in CELLS] + [("paired", n) for n in PAIRED_DIFFERENCES]
SETTINGS += [("independent", n) for n in INDEPENDENT]


@pytest.mark.parametrize("seeds", SEEDS)
@pytest.mark.parametrize(("kind", "name"), SETTINGS)
def test_the_interval_covers_at_its_nominal_rate(kind, name, seeds):
    interval, truth = simulated(kind, name, seeds)
    assert 0.93 <= coverage(interval, truth) <= 0.97, (kind, name, seeds, coverage(interval, truth))


@pytest.mark.parametrize("seeds", [(3, 5), (5, 3), (3, 10)])
@pytest.mark.parametrize("name", ["Table 4 per-timestep vs score-only", "seed-dominated"])
def test_an_independent_difference_of_unequal_seed_counts_covers_too(name, seeds):
    """A grid grown by seeds on one side only is compared independently (its seed lists differ)."""
    interval, truth = simulated("independent", name, seeds)
    assert 0.93 <= coverage(interval, truth) <= 0.97, (name, seeds, coverage(interval, truth))


def test_one_seed_covers_that_models_mean_over_the_test_scenes():
    rng = np.random.default_rng(7)
    sigma_seed, sigma_scene, sigma_residual = CELLS["Table 4 per-timestep (1)"]
    model = sigma_seed * rng.standard_normal((DRAWS, 1, 1))
    y = model + draw(rng, (0.0, sigma_scene, sigma_residual), 1)
    interval = cell_interval(y)
    assert not interval.seeds_vary
    assert 0.93 <= coverage(interval, model[:, 0, 0]) <= 0.97


@pytest.mark.parametrize("name", ["seed-dominated", "Table 4 sigma 0.02 (1)"])
def test_a_normal_quantile_at_three_seeds_fails_the_same_check(name):
    """The check can fail: with 3 seeds the seed term has 2 degrees of freedom, and 1.96 in place of
    t(2) = 4.30 covers far less than 95 % (the committed report's bootstrap had the same flaw)."""
    interval, truth = simulated("cell", name, 3)
    assert normal_quantile_coverage(interval, truth) < 0.93


def test_satterthwaites_df_for_the_whole_sum_undercovers_at_three_seeds():
    """Why the parts' df are averaged by their shares: Satterthwaite's df of the whole sum (squared shares),
    the usual choice, undercovers where a 2-df seed part meets a well-known scene part."""
    name = "Table 4 sigma 0.02 (1)"
    y = draw(rng_for("cell", name, 3), CELLS[name], 3)
    anova = two_way(y)
    seed_part, scene_part = anova.ms_seed / (3 * SCENES), anova.scene_variance / SCENES
    df = (seed_part + scene_part) ** 2 / (seed_part**2 / 2 + scene_part**2 / (SCENES - 1))
    half = stats.t.ppf(0.975, df) * np.sqrt(seed_part + scene_part)
    assert np.mean(np.abs(anova.mean) <= half) < 0.93 <= coverage(cell_interval(y))


def test_the_anova_agrees_with_statsmodels_sums_of_squares_and_reml():
    pd = pytest.importorskip("pandas")
    sm = pytest.importorskip("statsmodels.api")
    smf = pytest.importorskip("statsmodels.formula.api")
    rng = np.random.default_rng(3)
    y = draw(rng, (3.0, 2.0, 1.5), 4)[0, :, :15]  # (4 seeds, 15 scenes)
    frame = pd.DataFrame(
        [(v, f"s{i}", f"c{j}") for (i, j), v in np.ndenumerate(y)], columns=["y", "seed", "scene"]
    )
    table = sm.stats.anova_lm(smf.ols("y ~ C(seed) + C(scene)", frame).fit())
    anova = two_way(y)
    assert anova.ms_seed == pytest.approx(table.loc["C(seed)", "mean_sq"])
    assert anova.ms_scene == pytest.approx(table.loc["C(scene)", "mean_sq"])
    assert anova.ms_residual == pytest.approx(table.loc["Residual", "mean_sq"])
    frame["all"] = 1
    reml = sm.MixedLM.from_formula(
        "y ~ 1", groups="all", vc_formula={"seed": "0 + C(seed)", "scene": "0 + C(scene)"}, data=frame
    ).fit(reml=True)
    components = dict(zip(reml.model.exog_vc.names, reml.vcomp))
    assert anova.seed_variance == pytest.approx(components["seed"], rel=1e-3)
    assert anova.scene_variance == pytest.approx(components["scene"], rel=1e-3)
    assert anova.residual_variance == pytest.approx(reml.scale, rel=1e-3)


def test_a_difference_reports_both_intervals_ties_and_the_correlation():
    rng = np.random.default_rng(0)
    b = np.round(rng.uniform(0, 1, (3, 50)), 1)
    a = b + np.where(rng.uniform(size=(3, 50)) < 0.5, 0.0, 0.2)  # half the cells tie, the rest gain 0.2
    paired = difference(a, b, seeds_paired=True)
    assert paired.mean == pytest.approx(a.mean() - b.mean())
    assert paired.interval is paired.paired and paired.paired.low > 0
    assert paired.ties == pytest.approx(np.mean(a == b))
    assert paired.p_improvement == pytest.approx(np.mean(a > b) + paired.ties / 2)
    assert paired.correlation > 0.5  # the same seeds: their residuals move together
    apart = difference(a, b, seeds_paired=False)
    assert apart.paired is None and apart.interval is apart.independent and apart.correlation is None
    wins, ties = improvement_shares(a, b, seeds_paired=False)  # every seed of a against every seed of b
    assert wins == pytest.approx(np.mean(a[:, None, :] > b[None, :, :]))
    assert ties == pytest.approx(np.mean(a[:, None, :] == b[None, :, :]))
    with pytest.raises(ValueError, match="same seeds"):
        paired_interval(a, b[:2])
    with pytest.raises(ValueError, match="same"):
        difference(a, b[:, :10], seeds_paired=False)


def test_holm_adjusts_a_family_step_down():
    adjusted = holm([0.01, 0.04, 0.03, 0.5])
    assert adjusted == pytest.approx([0.04, 0.09, 0.09, 0.5])  # 4 x 0.01, max(3 x 0.03, 2 x 0.04), 1 x 0.5


def test_one_seed_covers_a_zero_inflated_mean_over_few_scenes():
    """One model's curves (conditioning fidelity) have the scenes as their only unit; PDMS-like values are
    zero in a third of the scenes."""
    rng = np.random.default_rng(11)
    values = np.where(rng.uniform(size=(DRAWS, 1, 60)) < 0.35, 0.0, rng.uniform(0.5, 1.0, (DRAWS, 1, 60)))
    interval = cell_interval(values)
    assert 0.93 <= coverage(interval, 0.65 * 0.75) <= 0.97


def coverage_table() -> str:
    """Every simulated coverage of this module's settings, as a Markdown table (`python
    tests/test_statistics.py`): the interval's and a normal quantile's."""
    lines = ["| interval | setting | 3 seeds | 5 seeds | 10 seeds | 3 seeds, 1.96 in place of t |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for kind, name in SETTINGS:
        runs = {seeds: simulated(kind, name, seeds) for seeds in SEEDS}
        rates = " | ".join(f"{coverage(*runs[seeds]):.3f}" for seeds in SEEDS)
        lines.append(f"| {kind} | {name} | {rates} | {normal_quantile_coverage(*runs[3]):.3f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(coverage_table())
