"""BEV pictures of planners' proposals, from the checkpoints that finished runs recorded: several test scenes
x methods, every proposal coloured by its PDMS from red (0) to green (1) as the paper's Fig. 5, and the
sampling-space grid of FlowR2A's proposals on one scene (r_high across columns, t_init down rows)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from flowr2a.sim.scorer import score
from flowr2a.viz.bev import draw_scene


def planner_from_record(record: dict):
    """(module, data module, sampling, evaluation, scorer config) of a finished run, its checkpoint loaded."""
    from flowr2a.app.build import build_data, load_trained

    cfg = OmegaConf.create(record["config"])
    job, data, sampling, evaluation = build_data(cfg)
    data.setup("test")
    module = load_trained(Path(record["training"]["checkpoint"]), cfg)
    module.eval()
    return module, data, sampling, evaluation, job.sim


@torch.no_grad()
def proposals_of(module, data, sampling, split: str, scene_indices: list[int], seed: int = 0):
    """Per scene: (Scene, proposals (N, 8, 3), PDMS (N,), index of the selected one)."""
    dataset = data.datasets[split]
    batch = next(iter(dataset.loader(len(scene_indices), shuffle=False, sampler=scene_indices)))
    features = module.model.encode_scene(batch)
    proposals, scores = module.model.propose(features, sampling, torch.Generator().manual_seed(seed))
    out = []
    for i, index in enumerate(scene_indices):
        scene = dataset.split.scene(index)
        poses = proposals[i].double().numpy()
        out.append((scene, poses, score(scene, poses, data.scorer).pdms, int(scores[i].argmax())))
    return out


CROP_MARGIN = 4.0  # m around the proposals and the ego
CROP_MIN_HALF = 8.0  # m: the smallest half-width of a panel, so that a tight bundle keeps its context
MAP_EXTENT = 40.0  # m of map and agents drawn around the ego before the crop


def draw_panel(ax, scene, poses, pdms, picked: int, title: str) -> None:
    """The scene, its proposals coloured by PDMS and the selected one in blue, cropped to the proposals:
    at ±40 m 64 proposals are a few pixels and every panel of a grid looks the same."""
    draw_scene(scene, ax, trajectories=poses, values=pdms, metric_name="PDMS", extent=MAP_EXTENT, title=title)
    ax.plot(-poses[picked, :, 1], poses[picked, :, 0], color="blue", lw=2.0, zorder=20)  # the selected one
    x_limits, y_limits = crop_box(-poses[..., 1], poses[..., 0])  # page x: -y (left +), page y: x, ego at 0
    ax.set_xlim(*x_limits)
    ax.set_ylim(*y_limits)
    legend = ax.get_legend()
    if legend is not None:
        legend.remove()


def crop_box(page_x: np.ndarray, page_y: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """A square (x limits, y limits) holding every point and the ego (0, 0) with CROP_MARGIN, of half-width
    at least CROP_MIN_HALF (square, so that panels of a grid share one shape and one scale per panel)."""
    spans = [(min(0.0, float(np.min(v))) - CROP_MARGIN, max(0.0, float(np.max(v))) + CROP_MARGIN)
             for v in (page_x, page_y)]  # fmt: skip
    half = max(CROP_MIN_HALF, *((high - low) / 2 for low, high in spans))
    return tuple(((low + high) / 2 - half, (low + high) / 2 + half) for low, high in spans)


def qualitative_grid(records: dict[str, dict], scene_indices: list[int], path: Path) -> Path:
    """Rows: test scenes; columns: methods (`records`: label -> a finished run of it)."""
    figure = Figure(figsize=(4.2 * len(records), 4.2 * len(scene_indices)), dpi=110, layout="constrained")
    FigureCanvasAgg(figure)
    for j, (label, record) in enumerate(records.items()):
        module, data, sampling, _, _ = planner_from_record(record)
        for i, (scene, poses, pdms, picked) in enumerate(
            proposals_of(module, data, sampling, "test", scene_indices)
        ):
            ax = figure.add_subplot(len(scene_indices), len(records), i * len(records) + j + 1)
            draw_panel(ax, scene, poses, pdms, picked,
                       f"{label}: {len(poses)} proposals, selected PDMS {pdms[picked]:.2f}")  # fmt: skip
    figure.savefig(path)
    return path


def sampling_space_grid(record: dict, scene_index: int, targets, t_inits, path: Path) -> Path:
    """FlowR2A's proposals on one scene for fixed r_high targets (columns) and t_init (rows)."""
    module, data, sampling, _, _ = planner_from_record(record)
    figure = Figure(figsize=(3.4 * len(targets), 3.4 * len(t_inits)), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    for i, t in enumerate(t_inits):
        for j, s in enumerate(targets):
            fixed = dataclasses.replace(sampling, s_min=s, s_max=s, t_min=t, t_max=t)
            ((scene, poses, pdms, picked),) = proposals_of(module, data, fixed, "test", [scene_index])
            ax = figure.add_subplot(len(t_inits), len(targets), i * len(targets) + j + 1)
            draw_panel(
                ax, scene, poses, pdms, picked, f"r_high={s:g}, t_init={t:g}: mean PDMS {np.mean(pdms):.2f}"
            )
    figure.savefig(path)
    return path
