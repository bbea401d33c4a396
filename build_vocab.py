"""Build the trajectory vocabulary and report how well it covers held-out human driving.

    python build_vocab.py                      # V = 1024 into reports/vocabulary
    python build_vocab.py vocab=paper out_dir=reports/vocabulary_8192

Writes into `out_dir`: vocabulary.npy (float32 (V, 40, 3)) with its sidecar vocabulary.json,
vocabulary.png (the entries, their endpoints, the coverage histogram), coverage.json and README.md.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from flowr2a.data.coverage import coverage, min_ade
from flowr2a.data.vocabulary import (
    VocabConfig,
    cluster,
    gather_trajectories,
    gtrs_view,
    held_out_trajectories,
    source_world,
)
from flowr2a.data.vocabulary_file import save_vocabulary, vocabulary_fingerprint
from flowr2a.world.config import WorldConfig

RESULT_FILES = ("vocabulary.npy", "vocabulary.json", "vocabulary.png", "coverage.json", "README.md")


def validate(cfg: DictConfig) -> tuple[WorldConfig, VocabConfig, Path]:
    world = WorldConfig.from_dict(OmegaConf.to_container(cfg.world, resolve=True))
    vocab = VocabConfig.from_dict(OmegaConf.to_container(cfg.vocab, resolve=True))
    out = Path(hydra.utils.to_absolute_path(cfg.out_dir))
    existing = [name for name in RESULT_FILES if (out / name).exists()]
    if existing and not cfg.overwrite:
        raise FileExistsError(
            f"{out} already holds {existing}; choose another out_dir or pass overwrite=true"
        )
    return world, vocab, out


def describe(vocab: np.ndarray) -> dict:
    """The statistics docs/method.md §3 quotes for the GTRS vocabulary, for comparison."""
    end = vocab[:, -1]  # (V, 3)
    first_speed = np.hypot(vocab[:, 0, 0], vocab[:, 0, 1]) / 0.1  # (V,) m/s over the first 0.1 s
    return {
        "x_range": [float(vocab[..., 0].min()), float(vocab[..., 0].max())],
        "y_range": [float(vocab[..., 1].min()), float(vocab[..., 1].max())],
        "heading_range": [float(vocab[..., 2].min()), float(vocab[..., 2].max())],
        "first_step_speed_median": float(np.median(first_speed)),
        "first_step_speed_max": float(first_speed.max()),
        "share_stationary": float((np.hypot(end[:, 0], end[:, 1]) < 0.1).mean()),  # end within 0.1 m
        "share_backward": float((end[:, 0] < -0.1).mean()),
        "share_end_lateral_over_2m": float((np.abs(end[:, 1]) > 2.0).mean()),
    }


def plot(vocab: np.ndarray, held_out: np.ndarray, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    # BEV convention: x (forward) up, y (left) to the left, so the plot's horizontal axis is -y.
    fig, axes = plt.subplots(1, 3, figsize=(17, 6.2), gridspec_kw={"width_ratios": [1.2, 1.2, 1]})
    end_speed = np.linalg.norm(vocab[:, -1, :2] - vocab[:, -6, :2], axis=-1) / 0.5  # (V,) over the last 0.5 s
    poses = np.concatenate([np.zeros((len(vocab), 1, 3)), vocab], axis=1)  # (V, 41, 3) from t0
    lines = LineCollection(np.stack([-poses[..., 1], poses[..., 0]], axis=-1), linewidths=0.4, cmap="viridis")
    lines.set_array(end_speed)
    axes[0].add_collection(lines)
    axes[0].autoscale()
    fig.colorbar(lines, ax=axes[0], label="speed at 4 s (m/s)")
    axes[0].set(
        title=f"{len(vocab)} entries (ego frame at t0)", xlabel="-y (m, left is left)", ylabel="x (m)"
    )

    view = gtrs_view(vocab)  # (V, 8, 3)
    dots = axes[1].scatter(-view[:, -1, 1], view[:, -1, 0], c=view[:, -1, 2], s=4, cmap="twilight_shifted")
    axes[1].scatter(
        -held_out[:, -1, 1], held_out[:, -1, 0], s=14, marker="x", c="k", lw=0.7, label="held-out human"
    )
    fig.colorbar(dots, ax=axes[1], label="heading at 4 s (rad)")
    axes[1].legend(loc="lower right")
    axes[1].set(title="4 s endpoints of the (8, 3) view", xlabel="-y (m)", ylabel="x (m)")
    for ax in axes[:2]:
        ax.set_aspect("equal", adjustable="datalim")

    ade_8, ade_40 = min_ade(vocab, held_out, view=True), min_ade(vocab, held_out, view=False)
    bins = np.linspace(0.0, max(2.0, float(np.percentile(ade_8, 99))), 30)
    axes[2].hist(ade_8, bins=bins, histtype="step", lw=2, label="8 poses (0.5 s)")
    axes[2].hist(ade_40, bins=bins, histtype="step", lw=2, label="40 poses (0.1 s)")
    axes[2].set(
        title=f"coverage: min-ADE of {len(held_out)}\nheld-out human trajectories",
        xlabel="distance to the nearest entry (m)",
        ylabel="trajectories",
    )
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_readme(report: dict, path: Path) -> None:
    cov, stats, cfg = report["coverage"], report["vocabulary"], report["config"]["vocab"]
    lines = [
        "# Trajectory vocabulary\n",
        f"Produced by `{report['command']}` ({report['seconds']['build']:.1f} s to build: "
        f"{report['seconds']['gather']:.1f} s gathering {report['num_trajectories']} trajectories from "
        f"{cfg['source_logs']} logs x {cfg['frames_per_log']} frames, {report['seconds']['cluster']:.1f} s k-means; "
        "one core of the machine that ran it).\n",
        f"Config fingerprint `{report['config_fingerprint']}`; array sha256 `{report['sha256']}`.\n",
        "![vocabulary](vocabulary.png)\n",
        f"## Coverage of {cov['num_held_out']} held-out human trajectories\n",
        f"Split `{cfg['holdout_split']}`, {cfg['holdout_logs']} logs of the world as configured; distance (m, xy) "
        "to the nearest vocabulary entry. min-FDE is at 4 s, the last pose of both the 8- and the 40-pose views.\n",
        "| metric | mean | median | p90 | within 1 m | within 2 m |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("min_ade_8", "min_ade_40", "min_fde"):
        row = cov[name]
        lines.append(
            f"| {name} | {row['mean']:.3f} | {row['median']:.3f} | {row['p90']:.3f} | "
            f"{row['within_1m']:.3f} | {row['within_2m']:.3f} |"
        )
    lines += [
        "\n## The entries, beside the GTRS 8192 vocabulary (docs/method.md §3)\n",
        "| statistic | this vocabulary | GTRS 8192 |",
        "|---|---|---|",
    ]
    gtrs = {
        "x_range": "-1.65 .. 58.9",
        "y_range": "-20.4 .. 22.9",
        "heading_range": "-1.66 .. 2.53",
        "first_step_speed_median": "5.1",
        "first_step_speed_max": "14.7",
        "share_stationary": "~0.13",
        "share_backward": "0.0015",
        "share_end_lateral_over_2m": "-",
    }
    for key, value in stats.items():
        shown = f"{value[0]:.2f} .. {value[1]:.2f}" if isinstance(value, list) else f"{value:.4f}"
        lines.append(f"| {key} | {shown} | {gtrs[key]} |")
    lines.append(
        "\nStanding still is one exact trajectory here (the world's poses have no noise), so k-means gives it "
        "a single entry (or very few); GTRS's ~13 % near-stationary entries presumably "
        "cluster the jitter of logged nuPlan poses. Lateral spread grows with V: k-means spends entries on "
        "the sparse tails (sharp turns, lane changes at speed) at a rate that flattens the data density."
    )
    path.write_text("\n".join(lines) + "\n")


def run(cfg: DictConfig, command: str) -> dict:
    """Build, save and report; returns the report (coverage.json)."""
    world, vocab_cfg, out = validate(cfg)
    frames = source_world(world, vocab_cfg).log.frames_per_log
    start = time.perf_counter()
    with tqdm(total=vocab_cfg.source_logs * frames, desc="gather human futures", unit="traj") as bar:
        trajectories = gather_trajectories(world, vocab_cfg, on_log=bar.update)
    gathered = time.perf_counter()
    print(f"k-means: {len(trajectories)} trajectories -> {vocab_cfg.size} entries")
    vocab = cluster(trajectories, vocab_cfg)
    built = time.perf_counter()
    with tqdm(
        total=vocab_cfg.holdout_logs * world.log.frames_per_log, desc="held-out humans", unit="traj"
    ) as bar:
        held_out = held_out_trajectories(world, vocab_cfg, on_log=bar.update)

    out.mkdir(parents=True, exist_ok=True)
    configs = {"world": world, "vocab": vocab_cfg}
    readable = {name: dataclasses.asdict(c) for name, c in configs.items()}
    config_fingerprint = vocabulary_fingerprint(world, vocab_cfg)
    save_vocabulary(out / "vocabulary.npy", vocab, config_fingerprint, config=readable)
    report = {
        "command": command,
        "config_fingerprint": config_fingerprint,
        "sha256": json.loads((out / "vocabulary.json").read_text())["sha256"],
        "num_trajectories": len(trajectories),
        "seconds": {"gather": gathered - start, "cluster": built - gathered, "build": built - start},
        "coverage": coverage(vocab, held_out),
        "vocabulary": describe(vocab),
        "config": {"vocab": readable["vocab"]},
    }
    (out / "coverage.json").write_text(json.dumps(report, indent=2) + "\n")
    write_readme(report, out / "README.md")
    plot(vocab, held_out, out / "vocabulary.png")
    return report


@hydra.main(version_base=None, config_path="conf", config_name="build_vocab")
def main(cfg: DictConfig) -> None:
    overrides = hydra.core.hydra_config.HydraConfig.get().overrides.task
    out = Path(hydra.utils.to_absolute_path(cfg.out_dir))
    run(cfg, " ".join(["python build_vocab.py", *overrides]))
    print((out / "README.md").read_text())


if __name__ == "__main__":
    main()
