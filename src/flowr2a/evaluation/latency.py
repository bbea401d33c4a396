"""Per-component inference latency of one scene, the paper's Table 7 breakdown: perception, reward encoder
(both guidance branches), denoising (all Euler steps, both branches and all N proposals batched per step)
and selector. Used by the evaluation (medians over test scenes, into the run record) and by
`benchmarks/bench_latency.py` (the N x K x t_min grid)."""

from __future__ import annotations

import statistics
import time

import torch

from flowr2a.flow.sampler import SamplingConfig
from flowr2a.models.flowr2a import FlowR2A

COMPONENTS = ("perception", "reward_encoder", "denoising", "selector")


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


@torch.no_grad()
def latency_breakdown(model: FlowR2A, batch: dict[str, torch.Tensor], sampling: SamplingConfig) -> dict:
    """Seconds per component (and `total`) to plan the scenes of `batch` (one scene: a latency); the
    steps of `FlowR2A.propose`, timed one by one."""
    out = {}
    out["perception"], features = _timed(lambda: model.encode_scene(batch))
    target, t_init = sampling.draw_controls(features.anchor.shape[0])  # (B, N) each
    out["reward_encoder"], conditions = _timed(
        lambda: model.guidance_conditions(target, sampling.guided_rewards)
    )
    out["denoising"], proposals = _timed(lambda: model.denoise(features, conditions, t_init, sampling))
    out["selector"], _ = _timed(lambda: model.selection_scores(features, proposals))
    out["total"] = sum(out[c] for c in COMPONENTS)
    return out


def median_latency_ms(
    model: FlowR2A, scenes: list[dict[str, torch.Tensor]], sampling: SamplingConfig
) -> dict:
    """`latency/<component>_ms`: medians over one-scene batches, after one warm-up call."""
    model.eval()
    latency_breakdown(model, scenes[0], sampling)
    runs = [latency_breakdown(model, scene, sampling) for scene in scenes]
    return {f"latency/{key}_ms": 1000 * statistics.median(r[key] for r in runs) for key in runs[0]}
