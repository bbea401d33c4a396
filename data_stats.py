"""Statistics of a labeled split: reward distributions over the vocabulary, hard-constraint violation shares
and onsets per scene type, what the pair draws' alpha does to drawn scores, and pictures of one scene's
rewards.

    python data_stats.py split=train out_dir=reports/dataset overwrite=true
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import matplotlib
import numpy as np
from omegaconf import DictConfig, OmegaConf

from flowr2a.config_renames import exit_if_renamed
from flowr2a.data.config import PairDrawsConfig
from flowr2a.data.pipeline import job_from_config, open_store_split
from flowr2a.data.statistics import (
    DISTRIBUTION_METRICS,
    sampled_scores,
    split_statistics,
    spread_scenes,
    violation_onsets,
    vocab_metric,
)
from flowr2a.sim.result import HARD_CONSTRAINTS
from flowr2a.viz.bev import draw_scene

matplotlib.use("Agg")  # files only, no display


def output_dir(cfg: DictConfig) -> Path:
    out = Path(hydra.utils.to_absolute_path(cfg.out_dir))
    if out.exists() and any(out.iterdir()) and not cfg.overwrite:
        raise FileExistsError(f"{out} already holds results; choose another out_dir or pass overwrite=true")
    return out


def markdown(stats: dict, sampled: dict, good: float, command: str) -> str:
    groups = list(stats)
    lines = [f"# Dataset statistics\n\nProduced by `{command}`.\n"]
    lines.append("Share of vocabulary entries violating each hard constraint (over all scene-entry pairs):\n")
    cols = [*HARD_CONSTRAINTS, "any"]
    lines += [
        "| group | scenes | " + " | ".join(c.upper() for c in cols) + f" | PDM score > {good:g} | human PDM score |"
    ]
    lines += ["|---" * (len(cols) + 4) + "|"]
    for g in groups:
        s = stats[g]
        shares = " | ".join(f"{s['violation_share'][c]:.3f}" for c in cols)
        lines.append(
            f"| {g} | {s['scenes']} | {shares} | {s['good_share']:.3f} | {s['human_pdm_score']:.3f} |"
        )
    lines.append(
        "\nFirst violating step (0.1 s steps; DAC on the 0.5 s grid), quartiles over violating entries:\n"
    )
    lines += ["| group | NC (collision) | TTC | DAC |", "|---|---|---|---|"]
    for g in groups:
        q = stats[g]["onset_step_quartiles"]
        lines.append(f"| {g} | {q['nc']} | {q['ttc']} | {q['dac']} |")
    lines.append(
        "\nReward distributions over the vocabulary (all scenes): shares of each level, or quantiles:\n"
    )
    lines += ["| metric | summary |", "|---|---|"]
    for m, summary in stats["all"]["distributions"].items():
        lines.append(f"| {m} | " + ", ".join(f"{k}={v:.3f}" for k, v in summary.items()) + " |")
    lines.append(f"\nPDM score of sampled pairs by sampler alpha (mean, share > {good:g}, share == 0):\n")
    lines += [f"| alpha | mean | > {good:g} | == 0 |", "|---|---|---|---|"]
    for alpha, scores in sampled.items():
        lines.append(
            f"| {alpha} | {scores.mean():.3f} | {np.mean(scores > good):.3f} | {np.mean(scores == 0):.3f} |"
        )
    return "\n".join(lines) + "\n"


def plot_distributions(split, scenes: np.ndarray, stats: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    for ax, metric in zip(axes[0], ("pdm_score", "ep_safe", "pdms")):
        ax.hist(vocab_metric(split, metric, scenes).ravel(), bins=50, color="tab:blue")
        ax.set(
            title=f"{metric} over all scene x vocabulary pairs", xlabel=metric, ylabel="pairs", yscale="log"
        )
    groups = [g for g in stats if g != "all"]
    width = 0.8 / max(len(groups), 1)
    x = np.arange(len(HARD_CONSTRAINTS) + 1)
    for i, g in enumerate(groups):
        shares = [stats[g]["violation_share"][c] for c in (*HARD_CONSTRAINTS, "any")]
        axes[1, 0].bar(x + i * width, shares, width, label=g)
    axes[1, 0].set_xticks(x + 0.4 - width / 2, [c.upper() for c in (*HARD_CONSTRAINTS, "any")])
    axes[1, 0].set(title="share of vocabulary violating, per scene type", ylim=(0, 1))
    axes[1, 0].legend(fontsize=8)
    onsets = violation_onsets(split, scenes)
    for name, steps in onsets.items():
        axes[1, 1].hist(
            steps[steps >= 0], bins=np.arange(0, 42, 1), histtype="step", linewidth=2, label=name.upper()
        )
    axes[1, 1].set(title="first violating step", xlabel="simulation step (0.1 s)", ylabel="pairs")
    axes[1, 1].legend()
    levels = [
        stats["all"]["distributions"][m]
        for m in DISTRIBUTION_METRICS
        if "share_1" in stats["all"]["distributions"][m]
    ]
    names = [m for m in DISTRIBUTION_METRICS if "share_1" in stats["all"]["distributions"][m]]
    axes[1, 2].bar(names, [lv["share_1"] for lv in levels], color="tab:green")
    axes[1, 2].set(title="share of pairs with the metric = 1", ylim=(0, 1))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_alpha_effect(sampled: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sampled), figsize=(5 * len(sampled), 3.8), sharey=True)
    for ax, (alpha, scores) in zip(np.atleast_1d(axes), sampled.items()):
        ax.hist(scores, bins=np.linspace(0, 1, 26), color="tab:purple")
        ax.set(title=f"alpha = {alpha}: PDM score of drawn pairs", xlabel="pdm_score", ylabel="pairs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scene_rewards(split, vocab: np.ndarray, index: int, path: Path) -> None:
    """One scene's vocabulary coloured by several rewards (the paper's reward-distribution figure)."""
    import matplotlib.pyplot as plt

    scene = split.scene(index)
    fig, axes = plt.subplots(1, 4, figsize=(28, 7))
    rewards = {
        m: vocab_metric(split, m, np.array([index]))[0] for m in ("pdm_score", "ep_safe", "ttc", "dac")
    }
    for ax, (name, values) in zip(axes, rewards.items()):
        draw_scene(scene, ax=ax, trajectories=vocab, values=values, metric_name=name, extent=45, title=name)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


@hydra.main(version_base=None, config_path="conf", config_name="data_stats")
def main(cfg: DictConfig) -> None:
    out = output_dir(cfg)
    job, vocab_cfg = job_from_config(cfg)
    pair_draws = PairDrawsConfig.from_dict(OmegaConf.to_container(cfg.pair_draws, resolve=True))
    split, vocab = open_store_split(job, vocab_cfg, cfg.split)
    scenes = spread_scenes(len(split), cfg.max_scenes)
    stats = split_statistics(split, scenes, cfg.good_score)
    metric = job.data.density.metric
    sampled = {
        a: sampled_scores(split, scenes, metric, a, pair_draws.eps, cfg.draws_per_scene, cfg.seed)
        for a in cfg.alphas
    }
    out.mkdir(parents=True, exist_ok=True)
    command = "python data_stats.py " + " ".join(hydra.core.hydra_config.HydraConfig.get().overrides.task)
    (out / "summary.json").write_text(json.dumps(stats, indent=2))
    (out / "README.md").write_text(markdown(stats, sampled, cfg.good_score, command.strip()))
    plot_distributions(split, scenes, stats, out / "distributions.png")
    plot_alpha_effect(sampled, out / "sampler_alpha.png")  # the file name of published reports
    for i in spread_scenes(len(split), cfg.example_scenes):
        plot_scene_rewards(split, vocab, int(i), out / f"scene_{i}_rewards.png")
    print((out / "README.md").read_text())


if __name__ == "__main__":
    exit_if_renamed()  # before Hydra parses the command line
    main()
