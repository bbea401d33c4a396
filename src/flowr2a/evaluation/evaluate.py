"""Evaluate a planner on a labeled split: per scene N proposals and the selector's pick, all of them simulated
by our scorer as NAVSIM evaluates a submission; the imitation anchor alone beside it.

Several inference-only points of one trained model (CFG scales, N, K, t_init and r_high ranges, selector
weights, a baseline's inference weights) are evaluated in one pass over the split: each batch is perceived
once, every point draws its proposals from its own generator (seeded as a single-point evaluation seeds
it, so a point's numbers do not depend on which others share the pass), and each scene is simulated in
one scorer call holding the anchor and every point's proposals as sets, each scored exactly as on its
own (`score_sets`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from itertools import islice

import numpy as np
import torch
from tqdm import tqdm

from flowr2a.data.dataset import DenseRewardDataset
from flowr2a.evaluation.latency import median_latency_ms
from flowr2a.evaluation.proposal_metrics import (
    EvaluationConfig,
    mean_over_scenes,
    metrics_of_scored,
    selection_metrics,
)
from flowr2a.models.planner import Planner
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.planners import display_name
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scene_pool import ScenePool
from flowr2a.sim.scorer import score_sets


@dataclass
class EvaluationPoint:
    """One inference configuration of a trained model: what `evaluate_points` evaluates, and its results."""

    sampling: SamplingConfig
    evaluation: EvaluationConfig
    model_knobs: dict | None = (
        None  # a baseline's `model` node with its inference_* keys (apply_inference_knobs)
    )
    metrics: dict[str, float] = field(default_factory=dict)
    # Per scene of the split (S,), the same metrics and the anchor's, with `scene_index`: what paired
    # statistics over scenes read (one column per metric, float32; `scene_index` int32).
    scene_metrics: dict[str, np.ndarray] = field(default_factory=dict)
    seconds: float = 0.0  # this point's share of the pass: its proposals, scoring and latency


@torch.no_grad()
def evaluate_planner(
    model: Planner,
    dataset: DenseRewardDataset,
    sampling: SamplingConfig,
    cfg: EvaluationConfig,
    scorer: ScorerConfig,
    seed: int,
    pool: ScenePool | None = None,
) -> dict[str, float]:
    """Means over the split's scenes of `selected@k/...`, `proposals/...`, `oracle/...` and `anchor/...`,
    and the per-component latency of planning one scene (`latency/<component>_ms`, medians).

    `model`: FlowR2A or a baseline planner: any `flowr2a.models.planner.Planner`."""
    point = EvaluationPoint(sampling, cfg)
    evaluate_points(model, dataset, [point], scorer, seed, pool)
    return point.metrics


@torch.no_grad()
def evaluate_points(
    model: Planner,
    dataset: DenseRewardDataset,
    points: list[EvaluationPoint],
    scorer: ScorerConfig,
    seed: int,
    pool: ScenePool | None = None,
    apply_knobs=None,
) -> list[EvaluationPoint]:
    """Evaluate every point in one pass over `dataset` (their `evaluation.split`, `test_scenes` for the
    test split, and `batch_size` must agree); fills each point's `metrics` and `seconds`.
    `apply_knobs(model_knobs)` sets a point's model inference knobs before it proposes (a baseline's
    `apply_inference_knobs`)."""
    if not points:
        raise ValueError("no evaluation points")
    passes = {p.evaluation.one_pass for p in points}
    if len(passes) > 1:
        raise ValueError(
            "points evaluated in one pass must share evaluation.split, test_scenes (on the test split) and "
            f"batch_size; got (split, test_scenes, batch_size) {sorted(passes, key=str)}"
        )
    split, test_scenes, batch_size = passes.pop()
    if split == "test" and len(dataset) != test_scenes:  # a store of another test size was passed
        raise ValueError(
            f"evaluation.test_scenes={test_scenes}, but the test split given holds {len(dataset)} scenes"
        )
    if apply_knobs is not None and any(p.model_knobs is None for p in points):
        # A point without knobs would run with whatever the point before it set.
        raise ValueError("with apply_knobs every point needs its model_knobs (its `model` config node)")
    generators = [torch.Generator().manual_seed(seed) for _ in points]
    pool = pool or ScenePool(1)
    model.eval()
    records: list[list[dict]] = [[] for _ in points]
    anchors: list[dict] = []
    scene_index: list[int] = []
    loader = dataset.loader(batch_size, shuffle=False)
    for batch in tqdm(loader, desc=f"evaluate {len(points)} point(s)", unit="batch"):
        start = time.perf_counter()
        features = model.encode_scene(batch)
        shared = (time.perf_counter() - start) / len(points)  # perception, split between the points
        proposals, scores = [], []
        for point, generator in zip(points, generators):
            start = time.perf_counter()
            if apply_knobs is not None:
                apply_knobs(point.model_knobs)
            p, s = model.propose(features, point.sampling, generator)  # (B, N, 8, 3), (B, N)
            proposals.append(p.double().cpu().numpy())
            scores.append(s.double().cpu().numpy())
            point.seconds += shared + time.perf_counter() - start
        start = time.perf_counter()
        scene_index += batch["scene_index"].tolist()
        scenes = [dataset.split.scene(i) for i in batch["scene_index"].tolist()]
        anchor = features.anchor.double().cpu().numpy()  # (B, 8, 3)
        per_scene = pool.map(
            scene_records,
            scenes,
            list(anchor),
            [[p[b] for p in proposals] for b in range(len(scenes))],
            [[s[b] for s in scores] for b in range(len(scenes))],
            [[pt.evaluation for pt in points]] * len(scenes),
            [scorer] * len(scenes),
        )
        scoring = (time.perf_counter() - start) / len(points)
        for anchor_metrics, point_metrics in per_scene:
            anchors.append(anchor_metrics)
            for i, metrics in enumerate(point_metrics):
                records[i].append(metrics)
        for point in points:
            point.seconds += scoring
    anchor_means = {f"anchor/{k}": v for k, v in mean_over_scenes(anchors).items()}
    anchor_columns = {f"anchor/{k}": v for k, v in per_scene_columns(anchors).items()}
    for point, point_records in zip(points, records):
        point.metrics = {**mean_over_scenes(point_records), **anchor_means, "scenes": float(len(anchors))}
        point.scene_metrics = {
            **per_scene_columns(point_records),
            **anchor_columns,
            "scene_index": np.asarray(scene_index, np.int32),
        }
        if point.evaluation.latency_scenes:
            start = time.perf_counter()
            if apply_knobs is not None:
                apply_knobs(point.model_knobs)
            singles = list(islice(dataset.loader(1, shuffle=False), point.evaluation.latency_scenes))
            point.metrics |= median_latency_ms(model, singles, point.sampling)
            point.metrics["latency/torch_threads"] = float(torch.get_num_threads())
            point.seconds += time.perf_counter() - start
    return points


def per_scene_columns(records: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Scene records -> one float32 column (S,) per metric (keys checked as `mean_over_scenes` does)."""
    mean_over_scenes(records)  # the same keys in every scene
    return {k: np.asarray([r[k] for r in records], dtype=np.float32) for k in sorted(records[0])}


def scene_records(scene, anchor, proposals, selector_scores, cfgs, scorer: ScorerConfig):
    """One scene: the anchor's metrics and each point's proposal metrics (a module-level function for the
    pool). The anchor and every point's proposals are sets of one scorer call, each scored as on its own."""
    sets = [np.asarray(anchor, dtype=np.float64)[None]] + [np.asarray(p, dtype=np.float64) for p in proposals]
    results = score_sets(scene, sets, scorer)
    anchor_metrics = metrics_of_scored(results[0], 0)
    return anchor_metrics, [
        selection_metrics(result, np.asarray(s, dtype=np.float64), cfg)
        for result, s, cfg in zip(results[1:], selector_scores, cfgs)
    ]


def results_table(metrics: dict[str, float], planner: str = "flowr2a") -> str:
    """Markdown: the planner's selected trajectory (Table 1 / 2 columns) beside the imitation anchor."""
    columns = ("pdms", "epdms", "nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "c")
    name = display_name(planner)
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
