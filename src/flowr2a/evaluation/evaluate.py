"""Evaluate a FlowR2A model on a labeled split: per scene N guided proposals, the selector's pick, all of
them simulated by our scorer as NAVSIM evaluates a submission; the imitation anchor alone beside it."""

from __future__ import annotations

from itertools import islice, repeat

import torch
from torch import nn
from tqdm import tqdm

from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.evaluation.latency import median_latency_ms
from flowr2a.evaluation.proposal_metrics import (
    EvaluationConfig,
    mean_over_scenes,
    scene_metrics,
    trajectory_metrics,
)
from flowr2a.flow.sampler import SamplingConfig
from flowr2a.models.flowr2a import FlowR2A
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scene_pool import ScenePool


@torch.no_grad()
def evaluate_planner(
    model: FlowR2A | nn.Module,
    dataset: DenseRewardDataset,
    sampling: SamplingConfig,
    cfg: EvaluationConfig,
    scorer: ScorerConfig,
    seed: int,
    pool: ScenePool | None = None,
) -> dict[str, float]:
    """Means over the split's scenes of `selected@k/...`, `proposals/...`, `oracle/...` and `anchor/...`,
    and the per-component latency of planning one scene (`latency/<component>_ms`, medians).

    `model`: FlowR2A or a baseline planner; any model with `encode_scene(batch)` and
    `propose(features, sampling, generator)` (and, for its latency, FlowR2A's steps or `timed_plan`)."""
    generator = torch.Generator().manual_seed(seed)
    pool = pool or ScenePool(1)
    model.eval()
    records = []
    loader = dataset.loader(cfg.batch_size, shuffle=False)
    for batch in tqdm(loader, desc="evaluate", unit="batch"):
        features = model.encode_scene(batch)
        proposals, scores = model.propose(features, sampling, generator)  # (B, N, 8, 3), (B, N)
        scenes = [dataset.split.scene(i) for i in batch["scene_index"].tolist()]
        records += pool.map(
            scene_records, scenes, list(proposals.double().cpu().numpy()), list(scores.cpu().numpy()),
            list(features.anchor.double().cpu().numpy()), repeat(cfg), repeat(scorer),
        )  # fmt: skip
    anchor = {f"anchor/{k}": v for k, v in mean_over_scenes([a for _, a in records]).items()}
    metrics = {**mean_over_scenes([r for r, _ in records]), **anchor, "scenes": float(len(records))}
    if cfg.latency_scenes:
        singles = list(islice(dataset.loader(1, shuffle=False), cfg.latency_scenes))
        metrics |= median_latency_ms(model, singles, sampling)
        metrics["latency/torch_threads"] = float(torch.get_num_threads())
    return metrics


def scene_records(scene, proposals, scores, anchor, cfg: EvaluationConfig, scorer: ScorerConfig):
    """One scene's proposal metrics and its anchor's metrics (a module-level function for the pool)."""
    return scene_metrics(scene, proposals, scores, cfg, scorer), trajectory_metrics(scene, anchor, scorer)


PLANNER_NAMES = {"flowr2a": "FlowR2A", "transfuser": "Transfuser", "hydra_mdp": "Hydra-MDP",
                 "diffusiondrive": "DiffusionDrive", "ipad": "iPad"}  # fmt: skip


def results_table(metrics: dict[str, float], planner: str = "flowr2a") -> str:
    """Markdown: the planner's selected trajectory (Table 1 / 2 columns) beside the imitation anchor."""
    columns = ("pdms", "epdms", "nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "c")
    name = PLANNER_NAMES.get(planner, planner)
    rows = [(f"{name} (selected of all)", "selected@all/"), ("imitation anchor", "anchor/")]
    lines = [
        "| planner | " + " | ".join(c.upper() for c in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for label, prefix in rows:
        cells = [f"{metrics[prefix + c]:.3f}" if prefix + c in metrics else "-" for c in columns]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    quality = [k for k in sorted(metrics) if k.startswith(("proposals/", "oracle/"))]
    lines.append("\n" + ", ".join(f"{k} = {metrics[k]:.3f}" for k in quality))
    latency = [k for k in sorted(metrics) if k.startswith("latency/") and k.endswith("_ms")]
    if latency:
        lines.append(", ".join(f"{k} = {metrics[k]:.1f}" for k in latency))
    return "\n".join(lines)
