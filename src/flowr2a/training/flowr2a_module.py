"""The LightningModule of FlowR2A: what differs from every planner's base (`PlannerModule`): both training
stages, their LR schedules and log prefixes, and the validation's condition-use curve. The model itself is
plain torch (`flowr2a.models.flowr2a`).

Stage 1 trains everything jointly: 40 x flow loss + the perception auxiliaries (agent class 10, box 1, BEV 14,
imitation 10) + 10 x the selector loss on its own vocabulary draw (paper, "Stage 1"; weights in conf/).
Stage 2 freezes all but the selector and trains it with the stage-2 heads (`ttc_time`, `ego_area`) on the
decoder's proposals, made with the inference sampling config and labeled online by our simulator, mixed with
the batch's vocabulary draw (`flowr2a.training.stages`). Online labels need the scenes and the scorer, which
reach it from the data module as they reach every planner (`PlannerModule.attach_data`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from omegaconf import DictConfig

from flowr2a.config_utils import from_dict, plain
from flowr2a.data.features import FeatureConfig
from flowr2a.models.flowr2a import FlowR2A, FlowR2AConfig
from flowr2a.models.perception_losses import PerceptionLossWeights, perception_losses
from flowr2a.models.reward_encoder import RewardVariant
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.models.selector_losses import selector_losses
from flowr2a.training.planner_module import OptimConfig, PlannerModule, warmup_cosine
from flowr2a.training.stages import StagesConfig


@dataclass(frozen=True)
class LossConfig:
    decoder: float = 40.0
    selector: float = 10.0
    perception: PerceptionLossWeights = field(default_factory=PerceptionLossWeights)
    selector_ttc_bound: float = 2.0  # s, the paper's t_bound of the continuous stage-2 TTC label

    def __post_init__(self):
        if self.selector_ttc_bound <= 0:
            raise ValueError(f"losses.selector_ttc_bound={self.selector_ttc_bound} must be > 0 (seconds)")


class FlowR2AModule(PlannerModule):
    """Built from plain dicts (the resolved config), which Lightning saves inside every checkpoint."""

    def __init__(
        self,
        model: dict,
        reward: dict,
        features: dict,
        vocab: dict,
        sigma: float,
        losses: dict,
        optim: dict,
        stages: dict,
        sampling: dict,
    ):
        super().__init__()
        if sigma < 0:
            raise ValueError(f"sigma={sigma} must be >= 0 (the std of the reward noise in training)")
        self.save_hyperparameters()  # `vocab` is kept only to refuse a checkpoint on another vocabulary
        self.variant = RewardVariant.from_dict(reward)
        self.model = FlowR2A(FlowR2AConfig.from_dict(model, FeatureConfig.from_dict(features)), self.variant)
        self.sigma = sigma
        self.loss_weights = from_dict(LossConfig, losses, "losses")
        self.optim = from_dict(OptimConfig, optim, "optim")
        self.stages = from_dict(StagesConfig, stages, "stages")
        self.stage2_sampling = from_dict(SamplingConfig, sampling, "sampling")  # proposals of stage 2
        self.variant.check_guided(self.stage2_sampling.guided_rewards, "stage2_sampling.guided_rewards")
        if self.stages.stage2_epochs and not self.model.cfg.selector.stage2_heads:
            raise ValueError(
                f"stages.stage2_epochs={self.stages.stage2_epochs} needs model.selector.stage2_heads=true "
                "(stage 2 trains the ttc_time and ego_area heads)"
            )

    @classmethod
    def from_config(cls, cfg: DictConfig) -> FlowR2AModule:
        model = plain(cfg, "model")
        model.pop("kind", None)
        return cls(
            model=model,
            **{key: plain(cfg, key) for key in ("reward", "features", "vocab", "losses", "optim")},
            sigma=float(cfg.sigma),
            stages=plain(cfg, "stages"),
            sampling=plain(cfg, "stage2_sampling"),
        )

    @property
    def stage(self) -> int:
        return self.stages.stage_of(self.current_epoch)

    @property
    def total_epochs(self) -> int:
        """The Trainer's max_epochs: stage 1 then stage 2."""
        return self.stages.total_epochs

    # ----------------------------------------------------------------------------------- losses
    def stage1_losses(self, batch: dict[str, torch.Tensor], features=None) -> dict[str, torch.Tensor]:
        """`features`: the batch's perception, where the caller has it already (validation)."""
        features = self.model.encode_scene(batch) if features is None else features
        out = {
            f"perception/{k}": v
            for k, v in perception_losses(features, batch, self.loss_weights.perception).items()
        }
        out["decoder/flow"] = self.model.decoder_loss(features, batch, self.sigma if self.training else 0.0)
        predictions = self.model.score_trajectories(features, batch["selector/trajectory"])
        out.update({f"selector/{k}": v for k, v in self._selector_losses(predictions, batch, False).items()})
        out["total"] = (
            out["perception/total"]
            + self.loss_weights.decoder * out["decoder/flow"]
            + self.loss_weights.selector * out["selector/total"]
        )
        return out

    def stage2_losses(self, batch: dict[str, torch.Tensor], split: str) -> dict[str, torch.Tensor]:
        with torch.no_grad():  # the frozen parts give the selector its inputs and the proposals
            features = self.model.encode_scene(batch)
            proposals = self.model.sample_proposals(features, self.stage2_sampling)  # (B, N, 8, 3)
        trajectories = torch.cat([proposals, batch["selector/trajectory"]], dim=1)  # (B, N + V2, 8, 3)
        labels = self.online_labeler().label(split, batch["scene_index"], trajectories)
        predictions = self.model.score_trajectories(features, trajectories)
        out = {f"selector/{k}": v for k, v in self._selector_losses(predictions, labels, True).items()}
        out["total"] = out["selector/total"]
        return out

    def _selector_losses(self, predictions, labels, stage2: bool) -> dict[str, torch.Tensor]:
        return selector_losses(
            predictions,
            labels,
            stage2,
            ttc_bound=self.loss_weights.selector_ttc_bound,
            ttc_time_cap=self.model.cfg.ttc_time_cap,
        )

    def losses(self, batch, split: str = "train") -> dict[str, torch.Tensor]:
        return self.stage1_losses(batch) if self.stage == 1 else self.stage2_losses(batch, split)

    def validation_step(self, batch, batch_index):
        if self.stage == 2:
            losses = self.stage2_losses(batch, "val")
        else:  # with the decoder's use of its condition, a learning curve beside the losses
            features = self.model.encode_scene(batch)
            losses = self.stage1_losses(batch, features)
            generator = torch.Generator().manual_seed(batch_index)  # the same path points every epoch
            use = self.model.condition_use(features, batch, generator)
            losses |= {f"decoder/{k}": v for k, v in use.items()}
        self.log_losses(losses, "val", len(batch["scene_index"]))

    def log_prefix(self, split: str) -> str:
        return f"{split}/" if self.stage == 1 else f"{split}/stage2/"

    # ----------------------------------------------------------------------------------- stage 2
    def on_train_epoch_start(self) -> None:
        if self.stage == 2:
            for name, parameter in self.model.named_parameters():
                parameter.requires_grad_(name.startswith("selector."))
            self.train()

    def train(self, mode: bool = True):
        """In stage 2 the frozen parts stay in eval mode (no dropout in the proposals or the features),
        whoever switches the module to training (Lightning does after every validation)."""
        super().train(mode)
        if mode and self.stage == 2:
            for part in (self.model.perception, self.model.reward_encoder, self.model.decoder):
                part.eval()
        return self

    # ------------------------------------------------------------------------------ optimisation
    def lr_factor(self, estimated_steps: int):
        """Each stage its own warm-up and cosine decay. Lightning estimates every epoch at stage 1's length;
        a stage-2 epoch covers a share of the scenes."""
        stage1_steps = round(estimated_steps * self.stages.stage1_epochs / self.stages.total_epochs)
        total = stage1_steps + max(
            1, round((estimated_steps - stage1_steps) * self.stages.stage2_scene_fraction)
        )
        floor = self.optim.min_lr / self.optim.lr
        stage2_scale = self.stages.stage2_lr / self.optim.lr

        def factor(step: int) -> float:
            if step < stage1_steps:
                return warmup_cosine(step, stage1_steps, self.optim.warmup_fraction, floor)
            return stage2_scale * warmup_cosine(
                step - stage1_steps, total - stage1_steps, self.optim.warmup_fraction, floor
            )

        return factor
