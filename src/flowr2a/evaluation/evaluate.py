"""Evaluate a FlowR2A model on a labeled split: per scene N guided proposals, the selector's pick, all of
them simulated by our scorer as NAVSIM evaluates a submission; the imitation anchor alone beside it."""

from __future__ import annotations

import torch
from tqdm import tqdm

from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.evaluation.proposal_metrics import (
    EvaluationConfig,
    mean_over_scenes,
    scene_metrics,
    trajectory_metrics,
)
from flowr2a.flow.sampler import SamplingConfig
from flowr2a.models.flowr2a import FlowR2A
from flowr2a.sim.config import ScorerConfig


@torch.no_grad()
def evaluate_planner(
    model: FlowR2A,
    dataset: DenseRewardDataset,
    sampling: SamplingConfig,
    cfg: EvaluationConfig,
    scorer: ScorerConfig,
    batch_size: int,
    seed: int,
) -> dict[str, float]:
    """Means over the split's scenes of `selected@k/...`, `proposals/...`, `oracle/...` and `anchor/...`."""
    generator = torch.Generator().manual_seed(seed)
    model.eval()
    records, anchors = [], []
    loader = dataset.loader(batch_size, shuffle=False)
    for batch in tqdm(loader, desc="evaluate", unit="batch"):
        features = model.encode_scene(batch)
        proposals, scores = model.propose(features, sampling, generator)  # (B, N, 8, 3), (B, N)
        for row, index in enumerate(batch["scene_index"].tolist()):
            scene = dataset.split.scene(index)
            records.append(
                scene_metrics(scene, proposals[row].double().numpy(), scores[row].numpy(), cfg, scorer)
            )
            anchors.append(trajectory_metrics(scene, features.anchor[row].double().numpy(), scorer))
    anchor = {f"anchor/{k}": v for k, v in mean_over_scenes(anchors).items()}
    return {**mean_over_scenes(records), **anchor, "scenes": float(len(records))}


def results_table(metrics: dict[str, float]) -> str:
    """Markdown: the selected trajectory (Table 1 / 2 columns) beside the imitation anchor."""
    columns = ("pdms", "epdms", "nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "c")
    rows = [("FlowR2A (selected of all)", "selected@all/"), ("imitation anchor", "anchor/")]
    lines = [
        "| planner | " + " | ".join(c.upper() for c in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for label, prefix in rows:
        cells = [f"{metrics[prefix + c]:.3f}" if prefix + c in metrics else "-" for c in columns]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    quality = [k for k in sorted(metrics) if k.startswith(("proposals/", "oracle/"))]
    lines.append("\n" + ", ".join(f"{k} = {metrics[k]:.3f}" for k in quality))
    return "\n".join(lines)
