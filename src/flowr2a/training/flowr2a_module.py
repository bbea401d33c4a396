"""The LightningModule of FlowR2A: losses, optimiser and schedule, logging. The model itself is plain torch
(`flowr2a.models.flowr2a`); this module only wires it to Lightning, as NAVSIM's agent contract does.

Stage 1 trains everything jointly: 40 x flow loss + the perception auxiliaries (agent class 10, box 1, BEV 14,
imitation 10) + 10 x the selector loss on its own vocabulary draw (paper, "Stage 1"; weights in conf/).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import lightning as L
import torch

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig
from flowr2a.models.flowr2a import FlowR2A, FlowR2AConfig
from flowr2a.models.perception_losses import PerceptionLossWeights, perception_losses
from flowr2a.models.reward_encoder import RewardVariant
from flowr2a.models.selector_losses import selector_losses


@dataclass(frozen=True)
class LossWeights:
    decoder: float = 40.0
    selector: float = 10.0
    perception: PerceptionLossWeights = field(default_factory=PerceptionLossWeights)


@dataclass(frozen=True)
class OptimConfig:
    lr: float = 3e-4
    weight_decay: float = 1e-4
    warmup_fraction: float = 0.03  # of all steps, at least one step
    min_lr: float = 1e-6

    def __post_init__(self):
        if self.lr <= 0 or not 0 <= self.warmup_fraction < 1 or self.min_lr < 0:
            raise ValueError(
                f"optim: lr={self.lr} > 0, warmup_fraction={self.warmup_fraction} in [0, 1), min_lr >= 0"
            )


class FlowR2AModule(L.LightningModule):
    """Built from plain dicts (the resolved config), which Lightning saves inside every checkpoint."""

    def __init__(self, model: dict, reward: dict, features: dict, sigma: float, losses: dict, optim: dict):
        super().__init__()
        if sigma < 0:
            raise ValueError(f"sigma={sigma} must be >= 0 (the std of the reward noise in training)")
        self.save_hyperparameters()
        feature_cfg = FeatureConfig.from_dict(features)
        self.variant = RewardVariant.from_dict(reward)
        self.model = FlowR2A(FlowR2AConfig.from_dict(model, feature_cfg), self.variant)
        self.sigma = sigma
        self.losses = from_dict(LossWeights, losses, "losses")
        self.optim = from_dict(OptimConfig, optim, "optim")

    def stage1_losses(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        features = self.model.encode_scene(batch)
        out = {
            f"perception/{k}": v
            for k, v in perception_losses(features, batch, self.losses.perception).items()
        }
        out["decoder/flow"] = self.model.decoder_loss(features, batch, self.sigma if self.training else 0.0)
        selector_input = batch["selector/trajectory"]
        predictions = self.model.score_trajectories(features, selector_input)
        out.update({f"selector/{k}": v for k, v in selector_losses(predictions, batch, stage2=False).items()})
        out["total"] = (
            out["perception/total"]
            + self.losses.decoder * out["decoder/flow"]
            + self.losses.selector * out["selector/total"]
        )
        return out

    def training_step(self, batch, batch_index):
        losses = self.stage1_losses(batch)
        self.log_dict({f"train/{k}": v for k, v in losses.items()}, batch_size=len(batch["scene_index"]))
        self.log("train_loss", losses["total"], prog_bar=True, batch_size=len(batch["scene_index"]))
        return losses["total"]

    def validation_step(self, batch, batch_index):
        losses = self.stage1_losses(batch)
        self.log_dict({f"val/{k}": v for k, v in losses.items()}, batch_size=len(batch["scene_index"]))
        self.log("val_loss", losses["total"], prog_bar=True, batch_size=len(batch["scene_index"]))

    def configure_optimizers(self):
        optimiser = torch.optim.AdamW(
            [p for p in self.parameters() if p.requires_grad],
            lr=self.optim.lr,
            weight_decay=self.optim.weight_decay,
        )
        total = max(1, int(self.trainer.estimated_stepping_batches))
        warmup = max(1, int(self.optim.warmup_fraction * total))
        floor = self.optim.min_lr / self.optim.lr

        def factor(step: int) -> float:  # linear warm-up, then cosine decay to min_lr
            if step < warmup:
                return (step + 1) / warmup
            progress = min(1.0, (step - warmup) / max(1, total - warmup))
            return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress))

        scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, factor)
        return {"optimizer": optimiser, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
