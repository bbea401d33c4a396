"""Inference latency of FlowR2A per scene, the paper's Table 7 breakdown: perception, reward encoder (both
guidance branches), denoising (all Euler steps, both branches and all N proposals batched per step), and
selector, for N in {4, 60}, K in {10, 20}, t_min in {0.5, 0.75} (t_max from conf/sampling), side by side.

Target (issue 4): denoising for N = 60 at most 1.5x that for N = 4.

    python benchmarks/bench_latency.py [--checkpoint path.ckpt] [--repeats 5] [--threads 1]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from flowr2a.data.features import FeatureConfig
from flowr2a.evaluation.latency import latency_breakdown
from flowr2a.models.flowr2a import FlowR2A, FlowR2AConfig
from flowr2a.models.reward_encoder import RewardVariant
from flowr2a.models.sampling_config import SamplingConfig


def default_model() -> FlowR2A:
    """The untrained model of train.py's composed default config (model/default, reward/per_timestep)."""
    with initialize_config_dir(str(Path(__file__).resolve().parents[1] / "conf"), version_base=None):
        cfg = compose("config")
    node = lambda key: OmegaConf.to_container(cfg[key], resolve=True)
    variant = RewardVariant.from_dict(node("reward"))
    return FlowR2A(FlowR2AConfig.from_dict(node("model"), FeatureConfig.from_dict(node("features"))), variant)


def one_scene_inputs() -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    return {
        "input/bev_input": (torch.rand(1, 8, 64, 64, generator=generator) < 0.1).to(torch.uint8),
        "input/ego_status": torch.randn(1, 44, generator=generator),
        "input/command": torch.ones(1, dtype=torch.long),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--checkpoint", default=None, help="a train.py checkpoint (default: the untrained default)"
    )
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.checkpoint:
        from flowr2a.training.flowr2a_module import FlowR2AModule

        model = FlowR2AModule.load_from_checkpoint(args.checkpoint, map_location="cpu").model
    else:
        model = default_model()
    model.eval()
    batch = one_scene_inputs()
    base = SamplingConfig()
    print(f"one scene, {args.threads} thread(s), median of {args.repeats}; milliseconds")
    print(f"{'N':>3} {'K':>3} {'t_min':>5} | perception  reward enc  denoising  selector  total")
    denoise = {}
    for n in (4, 60):
        for k in (10, 20):
            for t_min in (0.5, 0.75):
                sampling = dataclasses.replace(base, num_proposals=n, num_steps=k, t_min=t_min)
                latency_breakdown(model, batch, sampling)  # warm-up
                runs = [latency_breakdown(model, batch, sampling) for _ in range(args.repeats)]
                ms = {key: 1000 * statistics.median(r[key] for r in runs) for key in runs[0]}
                denoise[n, k, t_min] = ms["denoising"]
                print(
                    f"{n:>3} {k:>3} {t_min:>5} | {ms['perception']:>10.1f} {ms['reward_encoder']:>11.1f} "
                    f"{ms['denoising']:>10.1f} {ms['selector']:>9.1f} {ms['total']:>6.1f}"
                )
    for k in (10, 20):
        for t_min in (0.5, 0.75):
            ratio = denoise[60, k, t_min] / denoise[4, k, t_min]
            print(f"denoising N=60 / N=4 at K={k}, t_min={t_min}: {ratio:.2f}x (target <= 1.5x)")


if __name__ == "__main__":
    main()
