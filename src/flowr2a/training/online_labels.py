"""Labels made during training: a model's own proposals (FlowR2A's stage 2, with the vocabulary draws mixed
with them; iPad's refined proposals) simulated and scored by our scorer, as the evaluation will score the
pick.

Every trajectory of a scene is labeled in one scorer call with the evaluation's scorer config (EP
normalised pairwise against the reference plan, as NAVSIM evaluates), so proposals and vocabulary draws
carry labels of one definition; the store's vocabulary labels (EP normalised over the whole vocabulary)
would not be comparable with the proposals'.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import repeat

import numpy as np
import torch
from torch import Tensor

from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.scene_pool import ScenePool
from flowr2a.sim.scorer import score
from flowr2a.world.scene import Scene

# What the stage-2 selector loss reads (flowr2a.models.selector_losses), per trajectory.
STAGE2_LABELS = ("nc", "dac", "ep", "hc", "ttc_time", "ego_area")


def scene_labels(
    scene: Scene, trajectories: np.ndarray, scorer: ScorerConfig, names: tuple[str, ...] = STAGE2_LABELS
) -> dict[str, np.ndarray]:
    """Labels `names` (fields of flowr2a.sim.result.ScoreResult) of one scene's (P, 8, 3) trajectories; by
    default nc, dac, ep, hc (P,); ttc_time (P, 40); ego_area (P, 8, 2)."""
    result = score(scene, trajectories, scorer)
    return {name: np.asarray(getattr(result, name)) for name in names}


def label_online(
    scenes: list[Scene],
    trajectories: Tensor,
    scorer: ScorerConfig,
    pool: ScenePool | None = None,
    names: tuple[str, ...] = STAGE2_LABELS,
) -> dict[str, Tensor]:
    """Labels (B, P, ...) of `trajectories` (B, P, 8, 3) ego frame, one scorer call per scene."""
    arrays = list(trajectories.detach().double().cpu().numpy())  # B x (P, 8, 3)
    per_scene = (pool or ScenePool(1)).map(scene_labels, scenes, arrays, repeat(scorer), repeat(names))
    return {
        name: torch.from_numpy(np.stack([labels[name] for labels in per_scene]))
        .float()
        .to(trajectories.device)
        for name in names
    }


@dataclass(frozen=True)
class OnlineLabeler:
    """What labeling a batch online needs from the data, handed to every planner module the same way
    (`PlannerModule.attach_data`): the split's scenes by index, the evaluation's scorer, the scoring pool."""

    scenes: Callable[[str, Tensor], list[Scene]]  # (split, scene_index (B,)) -> the batch's scenes
    scorer: ScorerConfig
    pool: ScenePool | None = None

    @classmethod
    def of(cls, data) -> OnlineLabeler:
        """From a set-up DenseRewardDataModule."""
        return cls(data.scenes, data.scorer, data.scene_pool)

    def label(
        self, split: str, scene_index: Tensor, trajectories: Tensor, names: tuple[str, ...] = STAGE2_LABELS
    ) -> dict[str, Tensor]:
        """Labels (B, P, ...) of `trajectories` (B, P, 8, 3) of the scenes `scene_index` (B,) of `split`."""
        return label_online(self.scenes(split, scene_index), trajectories, self.scorer, self.pool, names)
