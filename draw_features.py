"""Draw one scene's model inputs beside its targets, to check what a planner sees and learns.

    python draw_features.py log_index=1 frame=2 out=outputs/features.png
    python draw_features.py features=paper out=outputs/features_paper.png

Generates log (seed, split, log_index) with the world config under `world`, takes frame `frame`, builds its
features with the config under `features` and writes to `out`: every `bev_input` channel, then
`bev_semantic` with the agent boxes and the human poses on top, and the scene's BEV picture for
comparison. Every panel is drawn in the same page frame as flowr2a.viz.bev (x forward up, y left left),
with the ego outline at its rear axle.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import hydra
import numpy as np
from hydra.utils import to_absolute_path
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon
from matplotlib.ticker import FuncFormatter
from omegaconf import DictConfig, OmegaConf

from flowr2a.data.features import FeatureConfig, build_features
from flowr2a.data.raster import BevGrid
from flowr2a.data.sensor_input import input_channels
from flowr2a.data.targets import BevClass
from flowr2a.viz import draw_scene
from flowr2a.viz.bev import EGO_FRONT, EGO_REAR, EGO_WIDTH
from flowr2a.world.config import WorldConfig
from flowr2a.world.generator import generate_log
from flowr2a.world.scene import DrivingCommand, Scene

log = logging.getLogger("draw_features")

PANELS_PER_ROW = 4
EGO_COLOR = "#ff7f0e"
AGENT_BOX_COLOR = "#2ca02c"
CLASS_COLORS = {  # BevClass -> colour, close to the scene picture's palette
    BevClass.BACKGROUND: "#ffffff",
    BevClass.ROAD: "#dcdcdc",
    BevClass.WALKWAY: "#7f7f7f",
    BevClass.CENTERLINE: "#f2c14e",
    BevClass.STATIC_OBJECT: "#8c564b",
    BevClass.VEHICLE: "#4c72b0",
    BevClass.PEDESTRIAN: "#8e44ad",
}


def validate_config(cfg: DictConfig) -> tuple[WorldConfig, FeatureConfig]:
    """Check the picture settings before any work; return the world and feature configs."""
    world = WorldConfig.from_dict(OmegaConf.to_container(cfg.world, resolve=True))
    features = FeatureConfig.from_dict(OmegaConf.to_container(cfg.features, resolve=True))
    frames = world.log.frames_per_log
    if not (isinstance(cfg.frame, int) and 0 <= cfg.frame < frames):
        raise ValueError(f"frame={cfg.frame} is out of range; a log has frames 0 .. {frames - 1}")
    if not str(cfg.out).lower().endswith(".png"):
        raise ValueError(f"out={cfg.out!r} must be a .png path")
    return world, features


def _page(xy: np.ndarray) -> np.ndarray:
    """Ego-frame (..., 2) -> page (..., 2): x up, y to the left (flowr2a.viz.bev)."""
    return np.stack([-xy[..., 1], xy[..., 0]], axis=-1)


def _box_page(box: np.ndarray, front: float, rear: float) -> np.ndarray:
    """(4, 2) page corners of an ego-frame box (x, y, heading, _, width) reaching `front` / `rear` of (x, y)."""
    x, y, heading, _, width = box
    c, s = np.cos(heading), np.sin(heading)
    local = np.array([[front, width / 2], [-rear, width / 2], [-rear, -width / 2], [front, -width / 2]])
    return _page(np.stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]], -1))


def _frame_axes(ax: Axes, grid: BevGrid, title: str) -> None:
    """Limits, labels and the ego outline of one panel."""
    (x0, x1), (y0, y1) = grid.x_range, grid.y_range
    ax.set_xlim(-y1, -y0)
    ax.set_ylim(x0, x1)
    ax.set_aspect("equal")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda u, _: f"{-u + 0.0:g}"))
    ax.tick_params(labelsize=6)
    ax.set_title(title, fontsize=8)
    ego = _box_page(np.array([0.0, 0.0, 0.0, 0.0, EGO_WIDTH]), EGO_FRONT, EGO_REAR)
    ax.add_patch(Polygon(ego, closed=True, facecolor="none", edgecolor=EGO_COLOR, linewidth=1.2, zorder=5))
    ax.plot(0.0, 0.0, marker="+", color=EGO_COLOR, markersize=5, zorder=5)


def _image(ax: Axes, image: np.ndarray, grid: BevGrid, **kwargs) -> None:
    """Draw an (H, W) grid image in the page frame: row 0 at the top (x_max), column 0 at the left (y_max)."""
    (x0, x1), (y0, y1) = grid.x_range, grid.y_range
    ax.imshow(image, extent=(-y1, -y0, x0, x1), origin="upper", interpolation="nearest", **kwargs)


def _draw_semantic(ax: Axes, features: dict, grid: BevGrid) -> None:
    cmap = ListedColormap([CLASS_COLORS[c] for c in BevClass])
    _image(ax, features["bev_semantic"], grid, cmap=cmap, vmin=-0.5, vmax=len(BevClass) - 0.5)
    for box in features["agent_boxes"][features["agent_valid"]]:
        corners = _box_page(box, 0.5 * box[3], 0.5 * box[3])
        ax.add_patch(
            Polygon(corners, closed=True, facecolor="none", edgecolor=AGENT_BOX_COLOR, linewidth=1.1)
        )
    poses = features["human_poses"][:, :2]
    line = _page(np.concatenate([np.zeros((1, 2)), poses]))
    ax.plot(line[:, 0], line[:, 1], color="black", linewidth=1.2, marker="o", markersize=2.5, zorder=6)
    handles = [
        Patch(facecolor=CLASS_COLORS[c], edgecolor="black", label=f"{int(c)} {c.name.lower()}")
        for c in BevClass
    ]
    handles.append(Patch(facecolor="none", edgecolor=AGENT_BOX_COLOR, label="agent_boxes"))
    handles.append(Line2D([], [], color="black", marker="o", markersize=2.5, label="human_poses"))
    handles.append(Patch(facecolor="none", edgecolor=EGO_COLOR, label="ego (t0), + rear axle"))
    ax.legend(handles=handles, loc="lower left", fontsize=6, framealpha=0.85, ncol=2)


def make_picture(cfg: DictConfig) -> Path:
    world, feature_cfg = validate_config(cfg)
    scene: Scene = generate_log(
        world, int(cfg.seed), str(cfg.split), int(cfg.log_index)
    )[int(cfg.frame)]
    features = build_features(scene, feature_cfg)
    names = input_channels(feature_cfg.inputs)
    input_rows = math.ceil(len(names) / PANELS_PER_ROW)

    figure = Figure(figsize=(13.0, 3.3 * input_rows + 6.6), dpi=130, layout="constrained")
    FigureCanvasAgg(figure)
    spec = figure.add_gridspec(input_rows + 2, PANELS_PER_ROW)
    in_grid, out_grid = feature_cfg.inputs.grid, feature_cfg.targets.grid
    for c, name in enumerate(names):
        ax = figure.add_subplot(spec[c // PANELS_PER_ROW, c % PANELS_PER_ROW])
        _image(ax, features["bev_input"][c], in_grid, cmap="Greys", vmin=0, vmax=1)
        _frame_axes(ax, in_grid, f"bev_input[{c}] {name}")

    ax = figure.add_subplot(spec[input_rows:, : PANELS_PER_ROW // 2])
    _draw_semantic(ax, features, out_grid)
    _frame_axes(ax, out_grid, "targets: bev_semantic, agent_boxes, human_poses")

    ax = figure.add_subplot(spec[input_rows:, PANELS_PER_ROW // 2 :])
    (x0, x1), (y0, y1) = in_grid.x_range, in_grid.y_range
    draw_scene(
        scene, ax=ax, extent=float(max(abs(v) for v in (x0, x1, y0, y1))), title="scene (ground truth, t0)"
    )
    ax.set_xlim(-y1, -y0)
    ax.set_ylim(x0, x1)

    speed = float(np.hypot(*scene.ego_state[3:5]))
    figure.suptitle(
        f"{scene.scene_type} | {scene.log_token} frame {scene.frame_index} | v = {speed:.1f} m/s | "
        f"command {DrivingCommand(scene.command).name} | inputs {features['bev_input'].shape}, "
        f"bev_semantic {features['bev_semantic'].shape}",
        fontsize=9,
    )
    out = Path(to_absolute_path(str(cfg.out)))
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    log.info("wrote %s", out)
    return out


@hydra.main(version_base=None, config_path="conf", config_name="draw_features")
def main(cfg: DictConfig) -> None:
    make_picture(cfg)


if __name__ == "__main__":
    main()
