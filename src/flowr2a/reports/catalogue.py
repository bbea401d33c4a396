"""Which grid each paper table is made of and how it is laid out (see reports/README.md for the commands)."""

from __future__ import annotations

import re

from flowr2a.planners import by_config_option
from flowr2a.reports.tables import Column, TableSpec

REWARD_CELLS = {"reward_score_only": "Score-only", "reward_sub_rewards": "+Sub-rewards",
                "reward_per_timestep": "+Per-timestep"}  # fmt: skip
SIGMA_CELLS = {"sigma_0": "σ=0", "sigma_002": "σ=0.02", "reward_per_timestep": "σ=0.05"}  # noqa: RUF001
# Planners by the `model=` option grids name them by: display names and proposal counts from the registry.
PLANNERS = {option: entry.display_name for option, entry in by_config_option().items()}
PROPOSALS = {option: entry.proposals for option, entry in by_config_option().items()}

# Every column of a score that exists in both NAVSIM versions names its version (NC, TTC and EP differ
# between v1 and v2); DAC is the same in both, C and PDMS exist in v1 only, DDC, TLC, LK, HC and EPDMS
# in v2 only.
V1 = tuple(Column(label, f"selected@all/{m}") for label, m in
           (("NC (v1)", "nc_v1"), ("DAC", "dac"), ("TTC (v1)", "ttc_v1"), ("C", "c"), ("EP (v1)", "ep_v1"),
            ("PDMS", "pdms")))  # fmt: skip
V2 = tuple(Column(f"{label} (v2)", f"selected@all/{m}") for label, m in
           (("DDC", "ddc"), ("TLC", "tlc"), ("EP", "ep"), ("LK", "lk"), ("HC", "hc"), ("EPDMS", "epdms")))  # fmt: skip
SINGLE = (
    Column("EP (v1)", "selected@all/ep_v1"),
    Column("TTC (v1)", "selected@all/ttc_v1"),
    Column("PDMS", "selected@all/pdms"),
)
VERSIONS = {"pdms": "PDMS", "ep": "EP (v2)", "ttc": "TTC (v2)"}  # Table 3's columns: the metric names
LATENCY = tuple(Column(f"{c} (ms)", f"latency/{k}_ms", 1.0) for c, k in
                (("Perception", "perception"), ("Reward enc.", "reward_encoder"), ("Denoising", "denoising"),
                 ("Selector", "selector"), ("Total", "total")))  # fmt: skip


# FlowR2A versus Hydra-MDP, diagnosed: the pick against the best of the same proposals (oracle), the pick's
# PDMS rank among them (x 100: 50 is a random pick's expectation, 100 the best) and how often it is the best.
SELECTION = (
    Column("PDMS (pick)", "selected@all/pdms"),
    Column("PDMS (oracle)", "oracle/pdms"),
    Column("Pick rank", "selector/pick_rank"),
    Column("Pick is best (%)", "selector/pick_is_best"),
)


def param(params: tuple, key: str) -> str:
    return dict(params)[key]


def in_order(key: str, labels: dict):
    order = list(labels)
    return dict(keep=lambda p: param(p, key) in labels, order=lambda p: order.index(param(p, key)),
                settings=lambda p: labels[param(p, key)])  # fmt: skip


def planner_order(params: tuple) -> int:
    return list(PLANNERS).index(param(params, "model"))


def planner_label(params: tuple, runs: list[dict] = ()) -> str:
    """`name (proposals)`: the registry's proposal label, its count read from the runs (`proposals/count`,
    what the evaluation chose among) where they recorded one: FlowR2A is `N=64` in the 64-proposal grid."""
    model = param(params, "model")
    label = PROPOSALS.get(model, "?")
    counts = {
        int(r["metrics"]["proposals/count"]) for r in runs if "proposals/count" in (r.get("metrics") or {})
    }
    if len(counts) == 1 and re.search(r"\d+", label):
        label = re.sub(r"\d+", str(counts.pop()), label)
    return f"{PLANNERS.get(model, model)} ({label})"


TABLES = (
    TableSpec("table4a_reward_granularity", "Table 4a: reward condition granularity (single proposal)", "table4",
              SINGLE, transpose=True, **in_order("cell", REWARD_CELLS)),
    TableSpec("table4b_reward_noise", "Table 4b: reward noise augmentation (single proposal)", "table4",
              SINGLE, transpose=True, **in_order("cell", SIGMA_CELLS)),
    TableSpec("table1_planners", "Table 1: planners on the test split (proposals in brackets; v1 and v2 scores)",
              "table1", (*V1, *V2), settings=planner_label, order=planner_order, labels_from_runs=True),
    TableSpec("table1_cost", "Table 1 (cost): training and evaluation wall time (s, this machine), one-scene "
              "planning latency (ms) and trainable parameters (M) of each planner", "table1",
              (Column("Training (s)", "cost/training_seconds", 1.0, 0), Column("Evaluation (s)", "cost/evaluation_seconds", 1.0, 0),
               Column("Latency (ms)", "latency/total_ms", 1.0), Column("Parameters (M)", "cost/parameters_m", 1.0, 2)),
              settings=planner_label, order=planner_order, labels_from_runs=True),
    TableSpec("table3_proposal_quality", "Table 3: proposal quality, the pick among 1, 4 and all 64 proposals, "
              "and mean / std over all proposals", "proposal_quality",
              (*(Column(f"{VERSIONS[m]}@{k}", f"selected@{k}/{m}") for m in ("pdms", "ep", "ttc") for k in (1, 4, "all")),
               Column("PDMS mean", "proposals/pdms_mean"), Column("PDMS std", "proposals/pdms_std")),
              settings=planner_label, order=planner_order, labels_from_runs=True),
    TableSpec("table7_latency", "Table 7: per-component latency of one-scene plans (ms, this machine) and PDMS",
              "latency", (*LATENCY, Column("PDMS", "selected@all/pdms")),
              settings=lambda p: ", ".join(f"{k.split('.')[-1]}={v}" for k, v in p)),
    TableSpec("table8_denoising_steps", "Table 8: PDMS versus the Euler steps K (N = 60)", "denoising_steps",
              (Column("PDMS", "selected@all/pdms"), Column("Denoising (ms)", "latency/denoising_ms", 1.0),
               Column("Total (ms)", "latency/total_ms", 1.0)),
              settings=lambda p: f"K={param(p, 'sampling.num_steps')}"),
    TableSpec("table9_selector_weights", "Table 9: the selector's aggregation weights (w_EP, w_TTC, w_HC)",
              "selector_weights", V1, settings=lambda p: param(p, "sampling.score_weights")),
    TableSpec("table_selection", "Diagnosis: each planner's pick against the best of its own proposals (oracle; "
              "FlowR2A 64 proposals), the pick's PDMS rank among them (50: random, 100: the best)",
              "proposal_quality", SELECTION, settings=planner_label, order=planner_order, labels_from_runs=True),
    TableSpec("table_learning_curve", "Diagnosis: FlowR2A and Hydra-MDP trained for 4, 8 and 16 stage-1 epochs "
              "(seed 0)", "learning_curve", SELECTION[:2],
              settings=lambda p: f"{PLANNERS[param(p, 'model')]}, {param(p, 'stages.stage1_epochs')} epochs",
              order=lambda p: (planner_order(p), int(param(p, "stages.stage1_epochs")))),
    TableSpec("table_data_scale", "Diagnosis: FlowR2A and Hydra-MDP trained on 1,000 and 2,000 scenes (seed 0)",
              "data_scale", SELECTION[:2],
              settings=lambda p: f"{PLANNERS[param(p, 'model')]}, {4 * int(param(p, 'data.train.num_logs')):,} scenes",
              order=lambda p: (planner_order(p), int(param(p, "data.train.num_logs")))),
    TableSpec("table_selector_training", "Diagnosis: FlowR2A's stage 2 (selector) trained longer and on every "
              "scene (seed 0)", "selector_training", SELECTION,
              settings=lambda p: f"stage-2 epochs {param(p, 'stages.stage2_epochs')}, scenes "
                                 f"{float(param(p, 'stages.stage2_scene_fraction')):.0%}"),
)  # fmt: skip
