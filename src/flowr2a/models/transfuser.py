"""Transfuser, the imitation planner (docs/method.md §6.1; paper Table 1's single-trajectory baseline).

The shared perception encoder already is NAVSIM's TransfuserModel: BEV tokens + status token, the trajectory
and agent queries through a transformer decoder, and its heads. Its trajectory head (an MLP, 8 poses,
heading tanh * pi, trained with L1 to the human trajectory at `losses.perception.imitation`) is Transfuser's
output, so this planner adds no module of its own: it is the perception encoder read as a planner, trained
with the perception losses alone. Its one proposal is that trajectory; the "anchor" row of the evaluation
is the same trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig
from flowr2a.models.perception import PerceptionConfig, PerceptionEncoder, SceneFeatures
from flowr2a.models.planner import BaselinePlanner
from flowr2a.models.sampling_config import SamplingConfig


@dataclass(frozen=True)
class TransfuserConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)

    @classmethod
    def from_dict(cls, data: dict | None, features: FeatureConfig) -> TransfuserConfig:
        data = dict(data or {})
        perception = PerceptionConfig.from_model_config(
            data.pop("perception", None), features, "model.perception"
        )
        from_dict(cls, data, "model")  # any other key is unknown
        return cls(perception=perception)


class Transfuser(BaselinePlanner):
    PLAN_STEP = "selection"  # its one trajectory (the imitation head ran in the perception step)

    def __init__(self, cfg: TransfuserConfig):
        super().__init__()
        self.cfg = cfg
        self.perception = PerceptionEncoder(cfg.perception)

    @classmethod
    def from_config(cls, model: dict, features: FeatureConfig, vocab: dict) -> Transfuser:
        return cls(TransfuserConfig.from_dict(model, features))

    def planner_losses(self, features, batch, split, online) -> dict[str, Tensor]:
        """None of its own: its trajectory is the imitation head, trained by the perception losses."""
        return {"total": features.anchor.new_zeros(())}

    @torch.no_grad()
    def propose(
        self, features: SceneFeatures, sampling: SamplingConfig, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """The one trajectory (B, 1, 8, 3) and a constant score (B, 1); `sampling` does not apply."""
        trajectory = features.anchor[:, None]  # (B, 1, 8, 3)
        return trajectory, torch.zeros(trajectory.shape[:2], device=trajectory.device)
