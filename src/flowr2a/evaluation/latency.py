"""Per-component inference latency of one scene, the paper's Table 7 breakdown: for FlowR2A perception, reward
encoder (both guidance branches), denoising (all Euler steps, both branches and all N proposals batched per
step) and selector; every other planner is timed by its own steps, which its model names in
`timed_plan(batch, sampling, step)` (each step run as `step(name, fn)`). Used by the evaluation (medians over
test scenes, into the run record) and by `benchmarks/bench_latency.py` (the N x K x t_min grid)."""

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
def flowr2a_plan(model: FlowR2A, batch: dict[str, torch.Tensor], sampling: SamplingConfig, step) -> None:
    """The steps of `FlowR2A.propose`, one `step(name, fn)` per component (COMPONENTS)."""
    features = step("perception", lambda: model.encode_scene(batch))
    target, t_init = sampling.draw_controls(features.anchor.shape[0])  # (B, N) each
    conditions = step("reward_encoder", lambda: model.guidance_conditions(target, sampling.guided_rewards))
    proposals = step("denoising", lambda: model.denoise(features, conditions, t_init, sampling))
    step("selector", lambda: model.selection_scores(features, proposals, sampling.score_weights))


@torch.no_grad()
def latency_breakdown(model, batch: dict[str, torch.Tensor], sampling: SamplingConfig) -> dict:
    """Seconds per component (and `total`) to plan the scenes of `batch` (one scene: a latency): FlowR2A's
    COMPONENTS, or the steps of another planner's `timed_plan`."""
    out = {}

    def step(name: str, fn):
        out[name], result = _timed(fn)
        return result

    if hasattr(model, "timed_plan"):
        model.timed_plan(batch, sampling, step)
    else:
        flowr2a_plan(model, batch, sampling, step)
    out["total"] = sum(out.values())
    return out


def median_latency_ms(model, scenes: list[dict[str, torch.Tensor]], sampling: SamplingConfig) -> dict:
    """`latency/<component>_ms`: medians over one-scene batches, after one warm-up call."""
    model.eval()
    latency_breakdown(model, scenes[0], sampling)
    runs = [latency_breakdown(model, scene, sampling) for scene in scenes]
    return {f"latency/{key}_ms": 1000 * statistics.median(r[key] for r in runs) for key in runs[0]}
