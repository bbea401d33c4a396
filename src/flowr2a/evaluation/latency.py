"""Per-component inference latency of one scene, the paper's Table 7 breakdown: every planner is timed by the
steps its model names in `timed_plan(batch, sampling, step)` (the `Planner` contract; each step run as
`step(name, fn)`): for FlowR2A perception, reward encoder (both guidance branches), denoising (all Euler
steps, both branches and all N proposals batched per step) and selector. Used by the evaluation (medians over
test scenes, into the run record) and by `benchmarks/bench_latency.py` (the N x K x t_min grid)."""

from __future__ import annotations

import statistics
import time

import torch

from flowr2a.models.planner import Planner
from flowr2a.models.sampling_config import SamplingConfig


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


@torch.no_grad()
def latency_breakdown(model: Planner, batch: dict[str, torch.Tensor], sampling: SamplingConfig) -> dict:
    """Seconds per component (and `total`) to plan the scenes of `batch` (one scene: a latency): the steps
    of the planner's `timed_plan` (FlowR2A's: `FlowR2A.LATENCY_STEPS`)."""
    out = {}

    def step(name: str, fn):
        out[name], result = _timed(fn)
        return result

    model.timed_plan(batch, sampling, step)
    out["total"] = sum(out.values())
    return out


def median_latency_ms(
    model: Planner, scenes: list[dict[str, torch.Tensor]], sampling: SamplingConfig
) -> dict:
    """`latency/<component>_ms`: medians over one-scene batches, after one warm-up call."""
    model.eval()
    latency_breakdown(model, scenes[0], sampling)
    runs = [latency_breakdown(model, scene, sampling) for scene in scenes]
    return {f"latency/{key}_ms": 1000 * statistics.median(r[key] for r in runs) for key in runs[0]}
