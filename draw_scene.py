"""Draw the BEV picture of one generated scene with a scored generic trajectory set.

    python draw_scene.py log_index=1 metric=ttc out=outputs/log1_ttc.png

Generates log (seed, split, log_index) with the world config under `world`, takes frame `frame`, rolls
out `num_trajectories` motion primitives from the ego's speed, scores them (see `score_for_picture`) and
writes the picture, the trajectories coloured by `metric`, to `out`.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import numpy as np
from hydra.utils import to_absolute_path
from omegaconf import DictConfig, OmegaConf

from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.motion_primitives import motion_primitives
from flowr2a.sim.reference_planner import planned_log
from flowr2a.sim.result import SCALAR_METRICS, ScoreResult
from flowr2a.viz import draw_scene
from flowr2a.world.config import WorldConfig
from flowr2a.world.scene import DrivingCommand, Scene

log = logging.getLogger("draw_scene")


# ====================================================================================================
# The scorer used for the picture (the batched one; the reference scorer gives the same numbers, slowly).
# ====================================================================================================
def score_for_picture(scene: Scene, trajectories: np.ndarray, config: ScorerConfig) -> ScoreResult:
    """Score (P, 40, 3) ego-frame trajectories in `scene` with the batched scorer."""
    from flowr2a.sim.scorer import score

    return score(scene, trajectories, config)


def validate_config(cfg: DictConfig) -> WorldConfig:
    """Check the picture settings before any work; return the world config."""
    if cfg.metric not in SCALAR_METRICS:
        raise ValueError(
            f"unknown metric {cfg.metric!r}; allowed (ScoreResult scalar fields): {', '.join(SCALAR_METRICS)}"
        )
    world = WorldConfig.from_dict(OmegaConf.to_container(cfg.world, resolve=True))
    frames = world.log.frames_per_log
    if not (isinstance(cfg.frame, int) and 0 <= cfg.frame < frames):
        raise ValueError(f"frame={cfg.frame} is out of range; a log has frames 0 .. {frames - 1}")
    if not (isinstance(cfg.num_trajectories, int) and cfg.num_trajectories >= 1):
        raise ValueError(f"num_trajectories={cfg.num_trajectories} must be a positive integer")
    if not (isinstance(cfg.extent, (int, float)) and cfg.extent > 0):
        raise ValueError(f"extent={cfg.extent} must be a positive number of metres")
    if not str(cfg.out).lower().endswith(".png"):
        raise ValueError(f"out={cfg.out!r} must be a .png path")
    return world


def make_picture(cfg: DictConfig) -> Path:
    world = validate_config(cfg)
    scorer = ScorerConfig.from_dict(OmegaConf.to_container(cfg.sim, resolve=True))
    scene = planned_log(world, int(cfg.seed), str(cfg.split), int(cfg.log_index), scorer, [int(cfg.frame)])[0]
    speed = float(np.hypot(*scene.ego_state[3:5]))
    trajectories = motion_primitives(speed, int(cfg.num_trajectories), int(cfg.seed))
    result = score_for_picture(scene, trajectories, scorer)
    values = np.asarray(getattr(result, cfg.metric), dtype=np.float64)
    finite = values[np.isfinite(values)]
    summary = (
        f"{cfg.metric}: mean {finite.mean():.2f}, best {finite.max():.2f}"
        if len(finite)
        else f"{cfg.metric}: all NaN"
    )
    title = (
        f"{scene.scene_type} | {scene.log_token} frame {scene.frame_index} | "
        f"v = {speed:.1f} m/s | command {DrivingCommand(scene.command).name}\n"
        f"{len(trajectories)} motion primitives, {summary}"
    )
    ax = draw_scene(
        scene,
        trajectories=trajectories,
        values=values,
        metric_name=cfg.metric,
        extent=float(cfg.extent),
        title=title,
    )
    out = Path(to_absolute_path(str(cfg.out)))
    out.parent.mkdir(parents=True, exist_ok=True)
    ax.figure.savefig(out)
    log.info("wrote %s (%s)", out, summary)
    return out


@hydra.main(version_base=None, config_path="conf", config_name="draw_scene")
def main(cfg: DictConfig) -> None:
    make_picture(cfg)


if __name__ == "__main__":
    main()
