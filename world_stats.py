"""World statistics: is the question meaningful? (hard constraints, multimodality, progress vs safety,
constant velocity vs human). Writes a Markdown table, a JSON file and a figure into `out_dir`.

    python world_stats.py num_logs=100
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from flowr2a.config_utils import from_dict
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.motion_primitives import motion_primitives
from flowr2a.sim.reference_planner import planned_log
from flowr2a.sim.result import HARD_CONSTRAINTS
from flowr2a.sim.scorer import score
from flowr2a.sim.world_statistics import (
    StatsConfig,
    constant_velocity_plan,
    failure_by_progress,
    scene_record,
)
from flowr2a.world.config import WorldConfig


def validate(cfg: DictConfig) -> tuple[WorldConfig, ScorerConfig, StatsConfig, Path]:
    world = WorldConfig.from_dict(OmegaConf.to_container(cfg.world, resolve=True))
    sim = ScorerConfig.from_dict(OmegaConf.to_container(cfg.sim, resolve=True))
    stats = from_dict(StatsConfig, OmegaConf.to_container(cfg.stats, resolve=True), "stats")
    frames = list(cfg.frames)
    bad = [f for f in frames if not (isinstance(f, int) and 0 <= f < world.log.frames_per_log)]
    if bad or not frames:
        raise ValueError(f"frames={frames}: each must be in 0 .. {world.log.frames_per_log - 1}")
    if cfg.num_logs < 1 or cfg.num_trajectories < 2:
        raise ValueError(
            f"num_logs={cfg.num_logs} must be >= 1 and num_trajectories={cfg.num_trajectories} >= 2"
        )
    out = Path(hydra.utils.to_absolute_path(cfg.out_dir))
    if out.exists() and any(out.iterdir()) and not cfg.overwrite:
        raise FileExistsError(f"{out} already holds results; choose another out_dir or pass overwrite=true")
    return world, sim, stats, out


def summarise(records: list[dict], stats: StatsConfig) -> dict:
    def block(rows):
        steps = {name: np.concatenate([r["steps"][name] for r in rows]) for name in ("nc", "ttc", "dac")}
        return {
            "scenes": len(rows),
            **{
                f"fail_{n}": float(np.mean([r[f"fail_{n}"] for r in rows]))
                for n in (*HARD_CONSTRAINTS, "any_hard")
            },
            **{
                f"{n}_step_quartiles": np.percentile(s[s >= 0], [25, 50, 75]).tolist()
                if (s >= 0).any()
                else None
                for n, s in steps.items()
            },
            **{
                f"human_fail_{n}": float(np.mean([r[f"human_fail_{n}"] for r in rows]))
                for n in (*HARD_CONSTRAINTS, "lk")
            },
            "scenes_with_2plus_modes": float(np.mean([r["modes"] >= 2 for r in rows])),
            "mean_modes": float(np.mean([r["modes"] for r in rows])),
            "scenes_with_2plus_maneuvers": float(np.mean([r["maneuvers"] >= 2 for r in rows])),
            "mean_maneuvers": float(np.mean([r["maneuvers"] for r in rows])),
            "human_pdms": float(np.mean([r["human_pdms"] for r in rows])),
            "cv_pdms": float(np.mean([r["cv_pdms"] for r in rows])),
            "human_epdms": float(np.mean([r["human_epdms"] for r in rows])),
            "cv_epdms": float(np.mean([r["cv_epdms"] for r in rows])),
        }

    types = sorted({r["scene_type"] for r in records})
    return {
        "all": block(records),
        **{t: block([r for r in records if r["scene_type"] == t]) for t in types},
        "hard_fail_by_progress_quantile": failure_by_progress(records, stats.progress_bins).tolist(),
    }


def write_markdown(summary: dict, path: Path, command: str) -> None:
    keys = [k for k in summary if k != "hard_fail_by_progress_quantile"]
    cols = [
        "scenes",
        *[f"fail_{n}" for n in (*HARD_CONSTRAINTS, "any_hard")],
        "scenes_with_2plus_modes",
        "mean_modes",
        "scenes_with_2plus_maneuvers",
        "mean_maneuvers",
        "human_pdms",
        "cv_pdms",
        "human_epdms",
        "cv_epdms",
    ]
    lines = [
        f"# World statistics\n\nProduced by `{command}`.\n",
        "| group | " + " | ".join(cols) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for k in keys:
        row = summary[k]
        lines.append(
            f"| {k} | "
            + " | ".join(f"{row[c]:.3f}" if isinstance(row[c], float) else str(row[c]) for c in cols)
            + " |"
        )
    human_cols = [f"human_fail_{n}" for n in (*HARD_CONSTRAINTS, "lk")]
    lines.append(
        "\nShare of scenes where the logged human itself fails a rule (the human penalty filter's cases):\n"
    )
    lines.append("| group | " + " | ".join(human_cols) + " |")
    lines.append("|---" * (len(human_cols) + 1) + "|")
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(f"{summary[k][c]:.3f}" for c in human_cols) + " |")
    lines.append("\nFirst failing simulation step (0.1 s), quartiles over failing trajectories:\n")
    lines.append("| group | NC | TTC | DAC (0.5 s resolution) |\n|---|---|---|---|")
    for k in keys:
        row = summary[k]
        lines.append(
            f"| {k} | {row['nc_step_quartiles']} | {row['ttc_step_quartiles']} | {row['dac_step_quartiles']} |"
        )
    quantiles = ", ".join(f"{v:.3f}" for v in summary["hard_fail_by_progress_quantile"])
    lines.append(
        f"\nShare failing any hard constraint by within-scene progress quantile (low -> high): {quantiles}\n"
    )
    path.write_text("\n".join(lines) + "\n")


def plot(records: list[dict], summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for name in ("nc", "ttc", "dac"):
        s = np.concatenate([r["steps"][name] for r in records])
        axes[0].hist(s[s >= 0], bins=np.arange(0, 42, 2), histtype="step", linewidth=2, label=name.upper())
    axes[0].set(
        title="first failing step of generic trajectories", xlabel="simulation step (0.1 s)", ylabel="count"
    )
    axes[0].legend()
    q = summary["hard_fail_by_progress_quantile"]
    axes[1].bar(np.arange(len(q)), q, color="tab:red")
    axes[1].set(
        title="hard-constraint failures vs progress",
        xlabel="within-scene progress quantile (low -> high)",
        ylabel="share failing NC/DAC/DDC/TLC/TTC",
        ylim=(0, 1),
    )
    modes = np.array([r["modes"] for r in records])
    maneuvers = np.array([r["maneuvers"] for r in records])
    top = max(modes.max(), maneuvers.max()) + 1
    axes[2].hist(
        [modes, maneuvers],
        bins=np.arange(0, top + 1) - 0.5,
        color=["tab:green", "tab:purple"],
        label=["endpoint clusters", "maneuver classes (lane x stop/go)"],
    )
    axes[2].set(title="distinct good actions per scene (EPDMS >= threshold)", xlabel="count", ylabel="scenes")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@hydra.main(version_base=None, config_path="conf", config_name="world_stats")
def main(cfg: DictConfig) -> None:
    world, sim, stats, out = validate(cfg)
    records = []
    jobs = [(log, frame) for log in range(cfg.num_logs) for frame in cfg.frames]
    with tqdm(total=len(jobs), desc="world stats", unit="scene") as bar:
        for log_index in range(cfg.num_logs):
            scenes = planned_log(world, cfg.seed, cfg.split, log_index, sim, list(cfg.frames))
            for scene in scenes:
                generic = motion_primitives(float(scene.ego_state[3]), int(cfg.num_trajectories), log_index)
                records.append(
                    scene_record(
                        scene,
                        generic,
                        score(scene, generic, sim),
                        score(scene, scene.human_poses[None], sim),
                        score(scene, constant_velocity_plan(scene)[None], sim),
                        stats,
                    )
                )
                bar.update(1)
    summary = summarise(records, stats)
    out.mkdir(parents=True, exist_ok=True)
    command = "python world_stats.py " + " ".join(hydra.core.hydra_config.HydraConfig.get().overrides.task)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    write_markdown(summary, out / "README.md", command.strip())
    plot(records, summary, out / "world_stats.png")
    print((out / "README.md").read_text())


if __name__ == "__main__":
    main()
