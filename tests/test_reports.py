"""Reports from a fixture run store: every table and figure is regenerated from the records alone, cells are
means +- std over seeds, a missing run shows as missing (never a number), and runs that are not finished or
that differ in any knob stay out."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from flowr2a.reports.grid_points import grid_configs, grid_points, sweep_params
from flowr2a.reports.results import GridResults, ResultsByGrid, metric_value
from flowr2a.tracking.knobs import run_fingerprint, training_fingerprint
from flowr2a.tracking.run_store import RunStore

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from conftest import composed  # noqa: E402

import report  # noqa: E402

SCORES = (
    "pdms",
    "epdms",
    "nc",
    "nc_v1",
    "dac",
    "ddc",
    "tlc",
    "ep",
    "ep_v1",
    "ttc",
    "ttc_v1",
    "lk",
    "hc",
    "c",
)


def write(
    root: Path,
    name: str,
    point,
    status: str,
    pdms: float,
    planner: str = "flowr2a",
    training=None,
    scenes=None,
    proposals: int = 64,
) -> None:
    """A run record of `point` whose every score is `pdms`; with `scenes` (S,), its per-scene metrics too."""
    metrics = {f"selected@{k}/{m}": pdms for k in ("all", "1", "4") for m in SCORES}
    metrics |= {"proposals/pdms_mean": pdms - 0.1, "proposals/pdms_std": 0.2, "proposals/count": float(proposals),
                "latency/total_ms": 10.0 + point.seed}  # fmt: skip
    record = {"run_id": name, "status": status, "started": name,
              "training_fingerprint": "t" if scenes is None else point.training_fingerprint,
              "run_fingerprint": point.run_fingerprint, "planner": planner, "grid": point.grid,
              "config": {"seed": point.seed}, "metrics": metrics, "evaluation_seconds": 30.0,
              "git": {"revision": "0123abcd", "dirty": False},
              "training": training or {"status": "trained", "seconds": 100.0 * (1 + point.seed)}}  # fmt: skip
    (root / name).mkdir(parents=True)
    if scenes is not None:
        columns = {key: np.full(len(scenes), pdms) for key in metrics} | {
            f"selected@{k}/{m}": scenes for k in ("all", "1", "4") for m in SCORES
        }
        np.savez(root / name / "scene_metrics.npz", scene_index=np.arange(len(scenes)), **columns)
        record["scene_metrics"] = "scene_metrics.npz"
    (root / name / "run.json").write_text(json.dumps(record))


TABLE1_PROPOSALS = {"default": 60, "transfuser": 1, "hydra_mdp": 60, "diffusiondrive": 20, "ipad": 64}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Table 4 with one run missing (score_only, seed 2) and a failed run in its place; Table 1 complete."""
    root = tmp_path_factory.mktemp("store")
    for i, point in enumerate(grid_points("table4")):
        cell = dict(point.params)["cell"]
        if cell == "reward_score_only" and point.seed == 2:
            write(root, f"failed{i}", point, "failed", 0.99)  # not a result
            continue
        base = {"reward_score_only": 0.80, "reward_sub_rewards": 0.85}.get(cell, 0.88)
        write(root, f"t4_{i:02d}", point, "done", base + 0.02 * point.seed)
    for i, point in enumerate(grid_points("table1")):
        model = dict(point.params)["model"]
        # FlowR2A's seed 0 reuses the model of a run outside the grid (trained in 500 s)
        reused = model == "default" and point.seed == 0
        training = {"status": "reused", "from_run": "elsewhere", "seconds": 0.0} if reused else None
        planner = "flowr2a" if model == "default" else model
        write(root, f"t1_{i:02d}", point, "done", 0.7 + 0.01 * point.seed, planner, training,
              proposals=TABLE1_PROPOSALS[model])  # fmt: skip
    other = grid_points("table4")[0]
    write(root, "elsewhere", other, "done", 0.5, training={"status": "trained", "seconds": 500.0})
    return root


def test_grid_points_follow_the_grid_file():
    assert sweep_params("table4")["seed"] == ["0", "1", "2"]
    points = grid_points("table4")
    assert len(points) == 15 and len({p.run_fingerprint for p in points}) == 15
    with pytest.raises(ValueError, match="available"):
        sweep_params("tabel4")


@pytest.fixture(scope="module")
def reported(store, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report")
    report.main(["--root", str(store), "--out", str(out), "--no-qualitative"])
    return out


def test_tables_are_means_over_seeds_and_a_missing_run_says_so(reported):
    tmp_path = reported
    table4a = (tmp_path / "table4a_reward_granularity.md").read_text()
    pdms = next(line for line in table4a.splitlines() if line.startswith("| PDMS"))
    # score_only: seeds 0, 1 only (0.80, 0.82) -> 81.0 +- 1.4 of 2/3; sub_rewards: 85, 87, 89 -> 87.0 +- 2.0
    assert pdms == "| PDMS | 81.0 ± 1.4 (2/3) | 87.0 ± 2.0 | 90.0 ± 2.0 |"
    tex = (tmp_path / "table4b_reward_noise.tex").read_text()
    assert r"\toprule" in tex and r"\bottomrule" in tex and r"$90.0 \pm 2.0$" in tex
    readme = (tmp_path / "README.md").read_text()
    assert "1 of 15 runs missing (cell=reward_score_only seed=2)" in readme
    assert "python train.py -m grid=table4" in readme
    assert "| PDMS | missing | missing | missing |" in (
        tmp_path / "table8_denoising_steps.md"
    ).read_text().replace("| K=2 | missing | missing | missing |", "| PDMS | missing | missing | missing |")
    for figure in ("fig_reward_ablation.png", "fig_cfg.png", "fig_selector.png", "fig_topk.png"):
        assert (tmp_path / figure).stat().st_size > 1000


def test_the_baselines_are_rows_of_table_1(reported):
    table1 = (reported / "table1_planners.md").read_text().splitlines()
    rows = {
        line.split("|")[1].strip(): line
        for line in table1
        if line.startswith("| ") and line.split("|")[1].strip()
    }
    assert set(rows) == {
        "FlowR2A (N=60)",
        "Transfuser (1)",
        "Hydra-MDP (V)",
        "DiffusionDrive (20)",
        "iPad (64)",
    }
    assert all("71.0 ± 1.0" in line and "missing" not in line for line in rows.values())


def test_the_cost_table_counts_the_training_of_a_reused_model_where_it_was_trained(reported):
    lines = (reported / "table1_cost.md").read_text().splitlines()
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in lines[4:]}
    assert len(rows) == 5
    # seeds 0, 1, 2 trained in 100, 200, 300 s; FlowR2A's seed 0 reused a 500 s training
    assert rows["Transfuser (1)"][:3] == ["200 ± 100", "30 ± 0", "11.0 ± 1.0"]
    assert rows["FlowR2A (N=60)"][0] == "333 ± 153"
    assert all(r[3] == "missing" for r in rows.values())  # no checkpoints in the fixture store


def test_a_run_with_another_knob_is_not_a_cell(store, tmp_path):
    root = tmp_path / "store"
    point = grid_points("table4", ["sampling.cfg_scale=2.0"])[0]  # table 4's first point, but another w
    write(root, "other", point, "done", 0.5)
    results = GridResults(RunStore(root), grid_points("table4"))
    assert all(c.missing for c in [results.cell(k, "selected@all/pdms") for k in results.settings()])


def test_selected_at_k_of_a_planner_with_fewer_proposals_is_its_output():
    record = {"metrics": {"selected@all/pdms": 0.7, "selected@1/pdms": 0.6, "proposals/count": 4.0}}
    assert metric_value(record, "selected@1/pdms") == 0.6
    assert metric_value(record, "selected@4/pdms") == 0.7  # 4 proposals: the pick among 4 is the output
    assert (
        metric_value({"metrics": {"selected@all/pdms": 0.7, "proposals/count": 64.0}}, "selected@4/pdms")
        is None
    )


def test_a_report_of_named_grids_keeps_the_other_entries(store, reported, tmp_path):
    out = tmp_path / "report"
    shutil.copytree(reported, out)
    kept = (out / "table4a_reward_granularity.md").read_text()
    rerun = tmp_path / "rerun_store"  # table1 only, every run scoring 0.6 now
    for i, point in enumerate(grid_points("table1")):
        model = dict(point.params)["model"]
        write(rerun, f"r1_{i:02d}", point, "done", 0.6, planner=model, proposals=TABLE1_PROPOSALS[model])
    nowhere = tmp_path / "no_evidence"
    args = ["--out", str(out), "--no-qualitative", "--grids", "table1", "--evidence", str(nowhere)]
    report.main(["--root", str(rerun), *args])
    assert (out / "table4a_reward_granularity.md").read_text() == kept
    assert "| Transfuser (1) | 60.0 ± 0.0 |" in (out / "table1_planners.md").read_text()
    readme = (out / "README.md").read_text().splitlines()
    rows = [line for line in readme if line.startswith("| [")]
    assert [row.split("]")[0] for row in rows] == [
        row.split("]")[0]
        for row in (reported / "README.md").read_text().splitlines()
        if row.startswith("| [")
    ]  # same entries, same order
    table4_row = next(row for row in rows if row.startswith("| [table4a"))
    assert "1 of 15 runs missing" in table4_row  # as the full report wrote it
    assert "all runs present" in next(row for row in rows if row.startswith("| [table1_planners"))
    assert "--grids table1" in readme[2]


def test_an_unknown_grid_to_report_is_refused_with_the_allowed_names(tmp_path):
    with pytest.raises(SystemExit, match=r"unknown grid\(s\) \['tabel1'\]; allowed: .*table1"):
        report.main(["--root", str(tmp_path), "--out", str(tmp_path / "out"), "--grids", "table1,tabel1"])
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_an_override_of_a_swept_key_narrows_the_grid_as_on_the_command_line():
    """`python train.py -m grid=table4 seed=0` runs seed 0 only: report.py and study.py read the same points."""
    assert {p.seed for p in grid_points("table4", ["seed=0"])} == {0}
    assert len(grid_points("table4", ["seed=0"])) == 5
    cells = grid_points("table4", ["cell=sigma_0,sigma_002"])
    assert {p.value("cell") for p in cells} == {"sigma_0", "sigma_002"} and len(cells) == 6
    assert grid_points("table4", ["data.root=elsewhere"])[0].params == grid_points("table4")[0].params


@pytest.mark.parametrize("grid", ["selector_weights", "table1"])
def test_grid_points_equal_a_composition_of_their_own_command_line(grid):
    """A grid is composed once per config-group choice and its plain swept values are set afterwards; each
    point must still be what Hydra composes from the point's own command line (dict-valued weights, model
    groups)."""
    points = [p for p in grid_points(grid) if p.seed == 1]
    configs = [cfg for p, cfg in grid_configs(grid) if p.seed == 2]  # the seed is the last one's
    assert len(points) == len(configs) > 1
    for point, cfg in zip(points, configs):
        alone = composed(*point.overrides)
        assert point.run_fingerprint == run_fingerprint(alone)
        assert point.training_fingerprint == training_fingerprint(alone)
        cfg.seed = 1
        assert run_fingerprint(cfg) == point.run_fingerprint


def test_bev_panels_are_cropped_to_the_proposals_and_the_ego():
    from flowr2a.reports.qualitative import CROP_MARGIN, CROP_MIN_HALF, crop_box

    forward = np.array([[0.0, 10.0, 30.0], [0.0, 12.0, 28.0]])  # page y of two proposals (forward, m)
    lateral = np.array([[0.0, -1.0, -3.0], [0.0, 1.0, 2.0]])  # page x (left +)
    (x_low, x_high), (y_low, y_high) = crop_box(lateral, forward)
    assert y_low == pytest.approx(-CROP_MARGIN) and y_high == pytest.approx(30.0 + CROP_MARGIN)
    assert x_high - x_low == pytest.approx(y_high - y_low)  # square, centred on the lateral span
    assert (x_low + x_high) / 2 == pytest.approx(-0.5)
    (x_low, x_high), (y_low, y_high) = crop_box(
        np.zeros((1, 3)), np.array([[0.0, 0.5, 1.0]])
    )  # standing still
    assert x_high - x_low == pytest.approx(2 * CROP_MIN_HALF) and y_low < 0 < 1.0 < y_high


def test_cells_of_runs_with_per_scene_metrics_show_a_ci_over_seeds_and_scenes(tmp_path):
    """Three seeds whose 50 scenes score 0.6 or 0.8 alternately (+ 0.01 x seed): the cell is their
    mean with a CI around it; a run without the file keeps the mean ± std form."""
    from flowr2a.reports.catalogue import TABLES
    from flowr2a.reports.tables import markdown

    spec = next(t for t in TABLES if t.grid == "table4" and t.name.startswith("table4a"))
    for i, point in enumerate(grid_points("table4")):
        write(tmp_path, f"r{i:02d}", point, "done", 0.70 + 0.01 * point.seed)
        if dict(point.params)["cell"] != "reward_score_only":
            pdms = np.where(np.arange(50) % 2 == 0, 0.6, 0.8) + 0.01 * point.seed
            scenes = {f"selected@all/{m}": pdms for m in SCORES}
            np.savez(tmp_path / f"r{i:02d}" / "scene_metrics.npz", scene_index=np.arange(50)[::-1], **scenes)
            record = json.loads((tmp_path / f"r{i:02d}" / "run.json").read_text())
            (tmp_path / f"r{i:02d}" / "run.json").write_text(
                json.dumps(record | {"scene_metrics": "scene_metrics.npz"})
            )
    results = GridResults(RunStore(tmp_path), grid_points("table4"))
    settings = {dict(s)["cell"]: s for s in results.settings()}
    cell = results.cell(settings["reward_sub_rewards"], "selected@all/pdms", 100.0)
    assert cell.scenes.shape == (3, 50) and cell.mean == pytest.approx(71.0)
    low, high = cell.ci
    assert low < 71.0 < high and high - low < 8.0
    assert results.cell(settings["reward_score_only"], "selected@all/pdms", 100.0).ci is None
    table = markdown(spec, results)
    assert "71.0 ± 1.0" in table and f"71.0 [{low:.1f}, {high:.1f}]" in table and "95 % CI" in table


# ------------------------------------------------------------------ paired statistics, claims, evidence
def test_a_difference_finds_a_constant_gain_paired_and_apart():
    from flowr2a.reports.statistics import difference, probability_of_improvement

    rng = np.random.default_rng(0)
    b = rng.random((3, 80))  # (seeds, scenes)
    a = b + 0.05
    same = difference(a, b, seeds_paired=True)  # seed i is one draw on both sides: the gain is exact
    assert same.mean == pytest.approx(0.05) and same.low == pytest.approx(0.05) == pytest.approx(same.high)
    assert same.p_improvement == 1.0 and same.ties == 0.0  # every scene, every seed
    apart = difference(a, b, seeds_paired=False)  # other models: a seed index pairs nothing
    assert apart.mean == pytest.approx(0.05) and apart.low < 0.05 < apart.high
    assert 0.5 < apart.p_improvement < 1.0
    assert probability_of_improvement(b, b) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="same"):
        difference(a, b[:, :10], seeds_paired=False)
    with pytest.raises(ValueError, match="same seeds"):
        difference(a, b[:2], seeds_paired=True)


@pytest.mark.parametrize(
    ("kind", "low", "high", "expected"),
    [("greater", 0.2, 3.0, "reproduced"), ("greater", -3.0, -0.1, "contradicted"),
     ("greater", -1.0, 2.0, "inconclusive"), ("equivalent", -0.8, 0.9, "reproduced"),
     ("equivalent", 1.2, 3.0, "contradicted"), ("equivalent", -0.5, 1.5, "inconclusive")],
)  # fmt: skip
def test_a_claims_verdict_follows_the_ci_of_its_difference_and_its_p_value_agrees(kind, low, high, expected):
    from scipy import stats

    from flowr2a.reports.claims import CLAIMS, p_value, verdict
    from flowr2a.reports.statistics import Interval

    claim = next(c for c in CLAIMS if c.kind == kind)
    df = 4.0
    interval = Interval((low + high) / 2, (high - low) / 2 / stats.t.ppf(0.975, df), df, True)
    assert (interval.low, interval.high) == pytest.approx((low, high))
    assert verdict(claim, interval) == expected
    assert (p_value(claim, interval) < 0.05) == (expected != "inconclusive")


def test_holm_keeps_only_the_verdicts_that_survive_the_family():
    from dataclasses import replace

    from flowr2a.reports.claims import CLAIMS, Answer, with_holm

    claims = [c for c in CLAIMS if c.kind == "greater"][:3]
    answers = [replace(Answer(c, v), p_value=p) for c, v, p in
               zip(claims, ["reproduced", "reproduced", "inconclusive"], [0.001, 0.03, 0.4])]  # fmt: skip
    # Holm: 3 x 0.001 < 0.05 stays; max(3 x 0.001, 2 x 0.03) = 0.06 does not
    assert [a.holm for a in with_holm(answers)] == ["reproduced", "inconclusive", "inconclusive"]


@pytest.fixture(scope="module")
def scene_store(tmp_path_factory):
    """Table 4 with 40 per-scene PDMS values per run: per-timestep 0.1 above sub-rewards on every scene,
    sub-rewards equal to score-only; sigma 0.02 without per-scene metrics; sigma 0 absent."""
    root = tmp_path_factory.mktemp("scene_store")
    base = np.where(np.arange(40) % 2 == 0, 0.5, 0.9)
    gain = {"reward_per_timestep": 0.1, "reward_sub_rewards": 0.0, "reward_score_only": 0.0}
    for i, point in enumerate(grid_points("table4")):
        cell = dict(point.params)["cell"]
        if cell == "sigma_0":
            continue
        scenes = None if cell == "sigma_002" else base + gain[cell] + 0.01 * point.seed
        write(root, f"s{i:02d}", point, "done", 0.0 if scenes is None else scenes.mean(), scenes=scenes)
    return root


def test_each_claim_is_answered_from_the_per_scene_metrics_by_its_rule(scene_store):
    from flowr2a.reports.claims import CLAIMS, answer

    cache = {}
    results_of = lambda grid: cache.setdefault(grid, GridResults(RunStore(scene_store), grid_points(grid)))
    answers = {c.text: answer(c, results_of) for c in CLAIMS}
    top = answers["Table 4a: per-timestep rewards beat sub-rewards (single proposal)"]
    assert top.verdict == "reproduced" and top.difference.mean == pytest.approx(10.0)
    assert top.difference.low > 0 and top.seeds == (3, 3) and top.difference.seeds_paired  # seeds 0-2 both
    assert not top.same_models and top.p_value < 0.05 and top.components.paired
    assert top.difference.p_improvement > 0.5
    tie = answers["Table 4a: sub-rewards beat the score alone (single proposal)"]
    assert tie.verdict == "inconclusive" and tie.difference.mean == pytest.approx(0.0)
    assert (
        answers["Table 4b: reward noise sigma 0.05 beats 0.02 (single proposal)"].verdict
        == "no per-scene data"
    )
    assert answers["Table 4b: reward noise sigma 0.02 beats none (single proposal)"].verdict == "missing"
    assert answers["Table 1: FlowR2A (60 proposals) beats the scoring planner Hydra-MDP"].verdict == "missing"


def test_a_report_writes_its_claims_and_evidence_and_a_fresh_clone_reproduces_it(
    scene_store, tmp_path, monkeypatch
):
    out = tmp_path / "paper"
    report.main(["--root", str(scene_store), "--out", str(out), "--no-qualitative"])
    claims_md = (out / "claims.md").read_text()
    assert "| **reproduced** |" in claims_md and "| **missing** |" in claims_md
    assert "claims.md" in (out / "README.md").read_text()
    assert (out / "fig_claims.png").stat().st_size > 1000
    assert "fig_claims.png" in (out / "README.md").read_text()
    evidence = sorted(p.parent.name for p in (out / "evidence").glob("*/run.json"))
    assert len(evidence) == 12 and all(
        (out / "evidence" / e / "scene_metrics.npz").is_file() for e in evidence[:3]
    )
    made = {p.name: p.read_bytes() for p in out.glob("*.md") if p.name != "README.md"}
    fresh = tmp_path / "clone"  # a fresh clone: the committed report and its evidence, no run store
    shutil.copytree(out, fresh)
    monkeypatch.chdir(tmp_path)  # where the default store (outputs/runs) is absent
    report.main(["--out", str(fresh), "--no-qualitative"])
    assert {p.name: p.read_bytes() for p in fresh.glob("*.md") if p.name != "README.md"} == made


def test_a_report_never_replaces_entries_with_emptier_ones(scene_store, tmp_path):
    out = tmp_path / "paper"
    report.main(
        ["--root", str(scene_store), "--out", str(out), "--no-qualitative", "--evidence", str(tmp_path / "e")]
    )
    table = (out / "table4a_reward_granularity.md").read_text()
    with pytest.raises(SystemExit, match="no such run store"):  # a mistyped --root: nothing written
        report.main(["--root", str(tmp_path / "runz"), "--out", str(out), "--no-qualitative"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit, match="no finished run"):
        report.main(["--root", str(empty), "--out", str(out), "--no-qualitative", "--evidence", str(empty)])
    half = tmp_path / "half"  # seed 0 only: more runs missing than the report shows
    for record in RunStore(scene_store).records:
        if record["config"]["seed"] == 0:
            shutil.copytree(record["dir"], half / record["run_id"])
    report.main(["--root", str(half), "--out", str(out), "--no-qualitative", "--evidence", str(empty)])
    assert (out / "table4a_reward_granularity.md").read_text() == table
    assert "1 of 15 runs missing" not in (out / "README.md").read_text()


def test_every_claim_side_names_one_setting_of_its_grid_and_the_study_runs_those_grids(tmp_path):
    from flowr2a.reports.claims import CLAIMS, _setting
    from flowr2a.reports.entries import report_grids

    empty = RunStore(tmp_path)
    for claim in CLAIMS:
        for side in (claim.a, claim.b):
            assert side.grid in report_grids()
            assert (
                dict(_setting(GridResults(empty, grid_points(side.grid)), side)).items()
                >= side.params.items()
            )


# ----------------------------------------------------------------------- evidence a stranger can audit
def test_no_committed_report_names_a_folder_of_the_machine_that_made_it():
    from flowr2a.portable_paths import ABSOLUTE

    found = [
        f"{path.relative_to(ROOT)}: {match.group(0)}"
        for path in (ROOT / "reports").rglob("*")
        if path.suffix in (".md", ".tex", ".json", ".csv", ".txt")
        for match in [ABSOLUTE.search(path.read_text())]
        if match
    ]
    assert not found


def test_a_committed_record_keeps_no_absolute_path_and_the_index_names_revisions_and_twins(tmp_path):
    from flowr2a.portable_paths import REPOSITORY
    from flowr2a.reports.evidence import evidence_record, write_evidence

    store = tmp_path / "store"
    point = grid_points("table4")[0]
    for name, dirty, scenes in (("a_old_with_scenes", True, np.arange(4.0)), ("b_new_without", False, None)):
        write(store, name, point, "done", 0.5, scenes=scenes)
        path = store / name / "run.json"
        record = json.loads(path.read_text()) | {
            "git": {"revision": "0123456789abcdef", "dirty": dirty},
            "command": ["/root/.pyenv/versions/3.11.7/bin/python", str(REPOSITORY / "train.py"), "-m"],
            "overrides": ["tracking.root=/work/other_checkout/outputs/runs"],
        }
        record["training"]["checkpoint"] = f"/home/u/flowr2a/outputs/runs/{name}/checkpoints/last.ckpt"
        path.write_text(json.dumps(record))
    runs = RunStore(store)
    committed = json.loads(evidence_record(runs.records[0]))
    assert committed["command"] == ["python", "train.py", "-m"]
    # a record that kept its working folder is cut there, wherever its checkout lies
    nested = json.loads((store / "b_new_without" / "run.json").read_text()) | {"cwd": "/home/u/src/flowr2a"}
    nested["training"]["checkpoint"] = "/home/u/src/flowr2a/outputs/runs/b/last.ckpt"
    nested["overrides"] = ["+env=/home/u/src/flowr2a/src:/opt/lib"]
    (store / "b_new_without" / "run.json").write_text(json.dumps(nested))
    cut = json.loads(evidence_record(RunStore(store).records[1]))
    assert cut["training"]["checkpoint"] == "outputs/runs/b/last.ckpt" and cut["cwd"] == "."
    assert cut["overrides"] == ["+env=src:lib"]
    assert committed["overrides"] == ["tracking.root=outputs/runs"]
    assert committed["training"]["checkpoint"] == "outputs/runs/a_old_with_scenes/checkpoints/last.ckpt"
    # one record per run fingerprint: per-scene metrics first, though older and dirty
    assert runs.chosen_runs()[point.run_fingerprint]["run_id"] == "a_old_with_scenes"
    write_evidence(runs.records, tmp_path / "evidence")
    index = (tmp_path / "evidence" / "README.md").read_text()
    row = next(line for line in index.splitlines() if line.startswith("| b_new_without"))
    assert "01234567" in row and "| no |" in row and "a_old_with_scenes, which cells take" in row
    assert "1 of them ran from a working tree with uncommitted changes" in index


def test_the_chosen_run_prefers_a_clean_tree_then_the_latest(tmp_path):
    point = grid_points("table4")[0]
    for name, dirty in (("r1", False), ("r2", True), ("r3", False)):
        write(tmp_path, name, point, "done", 0.5, scenes=np.arange(3.0))
        path = tmp_path / name / "run.json"
        path.write_text(json.dumps(json.loads(path.read_text()) | {"git": {"revision": "x", "dirty": dirty}}))
    assert RunStore(tmp_path).chosen_runs()[point.run_fingerprint]["run_id"] == "r3"


def test_a_cell_of_dirty_or_mixed_revision_runs_says_so(tmp_path):
    from flowr2a.reports.catalogue import TABLES
    from flowr2a.reports.provenance import LEGEND
    from flowr2a.reports.tables import markdown

    for i, point in enumerate(grid_points("table4")):
        write(tmp_path, f"r{i:02d}", point, "done", 0.7, scenes=np.full(5, 0.7) + 0.01 * np.arange(5))
        path = tmp_path / f"r{i:02d}" / "run.json"
        mixed = dict(point.params)["cell"] == "reward_sub_rewards"
        git = {"revision": f"rev{point.seed if mixed else 0}", "dirty": mixed and point.seed == 1}
        path.write_text(json.dumps(json.loads(path.read_text()) | {"git": git}))
    spec = next(t for t in TABLES if t.name.startswith("table4a"))
    table = markdown(spec, GridResults(RunStore(tmp_path), grid_points("table4")))
    pdms = next(line for line in table.splitlines() if line.startswith("| PDMS"))
    score_only, sub_rewards = pdms.split("|")[2:4]
    assert "†" not in score_only and "‡" not in score_only and sub_rewards.strip().endswith("†‡")
    assert LEGEND in table


def test_a_planner_row_names_the_proposals_its_runs_chose_among():
    from flowr2a.reports.catalogue import planner_label

    assert planner_label((("model", "default"),)) == "FlowR2A (N=60)"  # the registry's, with no run
    runs = [{"metrics": {"proposals/count": 64.0}}] * 3
    assert planner_label((("model", "default"),), runs) == "FlowR2A (N=64)"
    assert planner_label((("model", "hydra_mdp"),), runs) == "Hydra-MDP (V)"  # it picks from the vocabulary


def test_the_power_plan_buys_seeds_for_the_seed_term_and_scenes_for_the_scene_term():
    from flowr2a.reports.power import Components, Prices, plan

    prices = Prices(training_seconds=100.0, evaluation_seconds_per_scene=0.1)
    seeds_bound = Components(True, (9.0,), (1.0,), 0.0)  # sigma_seed 3: no test split helps
    scenes_bound = Components(True, (0.0,), (0.0,), 400.0)  # sigma_scene 20: seeds do not help
    seeded = plan(seeds_bound, 1.0, prices, have_seeds=3, have_scenes=200)
    assert seeded.scenes == 200 and seeded.seeds > 30 and seeded.half_width <= 1.0
    assert seeds_bound.half_width(seeded.seeds - 1, 200) > 1.0  # the fewest seeds that reach it
    assert seeded.training_seconds == pytest.approx(100.0 * (seeded.seeds - 3))
    scened = plan(scenes_bound, 1.0, prices, have_seeds=3, have_scenes=200, checkpoints_here=True)
    assert scened.seeds == 3 and scened.scenes >= 2000 and scened.training_seconds == 0.0
    assert scened.evaluation_seconds == pytest.approx(0.1 * scened.scenes * 3)  # every seed on the new split
    fresh = plan(scenes_bound, 1.0, prices, have_seeds=3, have_scenes=200)  # no checkpoint: train them again
    assert fresh.training_seconds == pytest.approx(300.0) and fresh.scenes == scened.scenes
    far = plan(Components(True, (1e6,), (0.0,), 0.0), 0.01, prices, 3, 200)
    assert far.seeds is None  # beyond MAX_SEEDS: said, not guessed


def test_study_plan_prints_each_claims_components_and_its_plan(scene_store):
    import study
    from flowr2a.reports.claims import CLAIMS, answer, plan_row

    text = study.power_plan(RunStore(scene_store), [], (1.0, 2.0))
    found = answer(CLAIMS[0], ResultsByGrid(RunStore(scene_store)))  # per-timestep against sub-rewards
    row = next(line for line in text.splitlines() if line.startswith("| Table 4a: per-timestep"))
    assert row == "| " + " | ".join(plan_row(found, (1.0, 2.0), local_checkpoints=True)) + " |"
    assert "| paired |" in row and "3 x 40, ±0.0" in row  # a constant per-seed gain: already exact
    missing = "Table 1: FlowR2A (60 proposals) beats the scoring planner Hydra-MDP: missing"
    assert "Not planned" in text and missing in text


def test_the_verdicts_depend_on_no_random_seed_of_the_analysis(scene_store):
    """The intervals are closed-form: the claims read the same whatever state the random generators are in
    (the committed report's bootstrap flipped a verdict with its own seed)."""
    import random

    from flowr2a.reports.claims import CLAIMS, answer, markdown

    def results_of(grid: str) -> GridResults:
        return GridResults(RunStore(scene_store), grid_points(grid))

    texts = set()
    for seed in (0, 1, 2):
        np.random.seed(seed)
        random.seed(seed)
        texts.add(markdown([answer(c, results_of) for c in CLAIMS]))
    assert len(texts) == 1


def test_the_plans_components_follow_the_design_and_refuse_a_side_of_one_seed():
    from flowr2a.reports.power import components_of
    from flowr2a.reports.variance_components import two_way

    rng = np.random.default_rng(4)
    a = 2.0 * rng.standard_normal((3, 1)) + rng.standard_normal((1, 50)) + rng.standard_normal((3, 50))
    b = a[::-1] + 0.5 * rng.standard_normal((3, 50))
    paired, apart = components_of(a, b, True), components_of(a, b, False)
    assert paired.seed == (two_way(a - b).seed_variance,) and len(paired.seed_intervals) == 1
    assert apart.seed == (two_way(a).seed_variance, two_way(b).seed_variance) and not apart.paired
    low, high = apart.seed_intervals[0]
    assert low <= apart.seed[0] <= high
    assert components_of(a[:1], b, False) is None and components_of(a[:1], b[:1], True) is None


def test_a_p_value_of_an_exact_zero_difference_is_one_and_nan_input_is_refused():
    from flowr2a.reports.claims import CLAIMS, p_value
    from flowr2a.reports.statistics import cell_interval, difference

    same = np.tile(np.linspace(0.0, 1.0, 10), (3, 1))
    zero = difference(same, same, seeds_paired=True).interval
    assert zero.standard_error == 0 and zero.p_above() == 0.5 == zero.p_below()
    assert p_value(next(c for c in CLAIMS if c.kind == "greater"), zero) == 1.0
    with pytest.raises(ValueError, match="non-finite"):
        cell_interval(np.where(same > 0.5, np.nan, same))


def test_a_claim_of_two_metrics_of_the_same_runs_counts_them_once(tmp_path):
    from flowr2a.reports.claims import CLAIMS, answer

    points = grid_points("selector")
    for i, point in enumerate(points):
        write(tmp_path, f"s{i}", point, "done", 0.7, scenes=np.linspace(0.5, 0.9, 10) + 0.01 * point.seed)
    claim = next(c for c in CLAIMS if c.a.grid == "selector" and c.kind == "greater")
    found = answer(claim, ResultsByGrid(RunStore(tmp_path)))
    assert found.provenance.runs == len(points)  # one evaluation per seed, not two
    assert found.prices.evaluation_seconds_per_scene == pytest.approx(30.0 / 10)  # once, not twice
    assert found.same_models and found.difference.seeds_paired


def test_sides_evaluated_on_other_test_scenes_are_not_compared(tmp_path):
    from flowr2a.reports.claims import CLAIMS, answer

    for i, point in enumerate(grid_points("table4")):
        write(tmp_path, f"t{i:02d}", point, "done", 0.7, scenes=np.linspace(0.5, 0.9, 10))
        if dict(point.params)["cell"] == "reward_sub_rewards":  # its runs read another world's test split
            path = tmp_path / f"t{i:02d}" / "run.json"
            record = json.loads(path.read_text())
            record["config"]["data"] = {"seed": 7}
            path.write_text(json.dumps(record))
    claim = CLAIMS[0]  # per-timestep against sub-rewards
    assert answer(claim, ResultsByGrid(RunStore(tmp_path))).verdict == "different test scenes"


def test_a_claim_with_a_side_of_one_seed_says_its_interval_holds_that_model_fixed(tmp_path):
    from flowr2a.reports.claims import CLAIMS, answer, markdown

    for i, point in enumerate(grid_points("table4")):
        cell = dict(point.params)["cell"]
        if cell == "reward_sub_rewards" and point.seed > 0:
            continue  # one seed of sub-rewards only
        write(tmp_path, f"t{i:02d}", point, "done", 0.7, scenes=np.linspace(0.5, 0.9, 10) + 0.01 * point.seed)
    found = answer(CLAIMS[0], ResultsByGrid(RunStore(tmp_path)))
    assert found.seeds == (3, 1) and not found.difference.seeds_paired
    assert not found.difference.interval.seeds_vary and found.components is None
    row = next(line for line in markdown([found]).splitlines() if line.startswith("| Table 4a: per-timestep"))
    assert "df) ¹ |" in row
