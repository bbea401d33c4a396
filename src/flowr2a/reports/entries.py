"""Every entry of the paper report: the tables (`catalogue.TABLES`) and the figures, each made of one grid."""

from __future__ import annotations

from flowr2a.reports import figures
from flowr2a.reports.catalogue import TABLES
from flowr2a.reports.claims import claim_grids

FIGURES = (  # (file, grid, function, what it shows)
    ("fig_reward_ablation.png", "reward_target", figures.reward_target,
     "single-proposal PDMS versus the target score of r_high, per reward variant and noise scale"),
    ("fig_cfg.png", "cfg", figures.cfg_scale, "PDMS, EP, TTC versus the CFG scale (single proposal)"),
    ("fig_selector.png", "selector", figures.selector_effect, "PDMS, EP, TTC versus the proposals the selector scores"),
    ("fig_sampling_space.png", "sampling_space", figures.sampling_space, "PDMS over the r_high x t_init ranges"),
    ("fig_objective_balance.png", "objective_balance", figures.objective_balance, "EP / TTC trade-off by s_min"),
    ("fig_topk.png", "proposal_quality", figures.topk_comparison, "each planner's pick among 1, 4, all proposals"),
    ("fig_learning_curve.png", "learning_curve", figures.learning_curve,
     "FlowR2A and Hydra-MDP: the pick and the best proposal versus stage-1 epochs"),
)  # fmt: skip


def report_grids() -> tuple[str, ...]:
    """Every grid some table, figure or claim is made of, in report order."""
    grids = [spec.grid for spec in TABLES] + [grid for _, grid, _, _ in FIGURES] + list(claim_grids())
    return tuple(dict.fromkeys(grids))
