"""The one LightningModule of every baseline planner (Transfuser, Hydra-MDP, DiffusionDrive, iPad): the
planners' base (`PlannerModule`: steps, logging, AdamW + warm-up-cosine from `optim`, the data module's
data) around the baseline's plain-torch model (`flowr2a.models.<name>`, a `BaselinePlanner` named by its
registry entry), with the same perception losses as FlowR2A (`losses.perception`) plus the model's own
planner losses.

A baseline has one training stage: it trains for `epochs` (= stages.stage1_epochs) and `total_epochs` is
what the Trainer's max_epochs must be; FlowR2A's stage 2 does not apply. What a model needs from the data
(the vocabulary, the train split's human trajectories, the labels of the whole vocabulary) it takes in its
`take_data`; online labels of its proposals reach it through the base's `OnlineLabeler`.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig

from flowr2a.config_utils import from_dict, plain
from flowr2a.data.features import FeatureConfig
from flowr2a.models.perception_losses import PerceptionLossWeights, perception_losses
from flowr2a.planners import check_kind
from flowr2a.training.planner_module import OptimConfig, PlannerModule


class BaselineModule(PlannerModule):
    """Built from plain dicts (the resolved config), which Lightning saves inside every checkpoint. `kind`
    (model.kind) picks the model; a checkpoint saved before it was an argument is loaded with its kind
    given (`flowr2a.training.planners.load_planner`)."""

    def __init__(
        self,
        model: dict,
        features: dict,
        vocab: dict,
        perception_losses: dict,
        optim: dict,
        epochs: int,
        kind: str | None = None,
    ):
        super().__init__()
        if epochs < 1:
            raise ValueError(f"stages.stage1_epochs={epochs} must be >= 1 (a baseline's training epochs)")
        if kind is None or kind == "flowr2a":
            raise ValueError(f"kind={kind!r}: a baseline module needs its baseline's model.kind")
        self.save_hyperparameters()  # `vocab` also lets evaluation refuse a checkpoint on another vocabulary
        self.kind = kind
        self.features_cfg = FeatureConfig.from_dict(features)
        self.perception_weights = from_dict(PerceptionLossWeights, perception_losses, "losses.perception")
        self.optim = from_dict(OptimConfig, optim, "optim")
        self.epochs = epochs
        self.model = check_kind(kind).model_class().from_config(model, self.features_cfg, vocab)

    @classmethod
    def from_config(cls, cfg: DictConfig) -> BaselineModule:
        """From its model node, the shared perception-loss weights and optimiser, and stage 1's epochs."""
        model = plain(cfg, "model")
        kind = model.pop("kind")
        return cls(
            model=model,
            features=plain(cfg, "features"),
            vocab=plain(cfg, "vocab"),
            perception_losses=plain(cfg, "losses")["perception"],
            optim=plain(cfg, "optim"),
            epochs=int(cfg.stages.stage1_epochs),
            kind=kind,
        )

    @property
    def total_epochs(self) -> int:
        """The Trainer's max_epochs: one stage only."""
        return self.epochs

    def setup(self, stage: str) -> None:
        if stage == "fit" and getattr(self.trainer, "datamodule", None) is None:
            raise RuntimeError(
                f"{type(self).__name__} ({self.kind}) reads its data from trainer.datamodule: "
                "fit with datamodule="
            )
        super().setup(stage)

    def attach_data(self, data, fit: bool) -> None:
        super().attach_data(data, fit)
        self.model.take_data(data, fit)

    def apply_inference_knobs(self, model: dict) -> None:
        """The registry entry's inference keys of the `model` node, given to the model."""
        keys = check_kind(self.kind).inference_keys
        self.model.apply_inference_knobs({k: model[k] for k in keys if k in model})

    def losses(self, batch: dict[str, torch.Tensor], split: str = "train") -> dict[str, torch.Tensor]:
        features = self.model.encode_scene(batch)
        out = {
            f"perception/{k}": v
            for k, v in perception_losses(features, batch, self.perception_weights).items()
        }
        planner = self.model.planner_losses(features, batch, split, self.online)
        out.update({f"planner/{k}": v for k, v in planner.items()})
        out["total"] = out["perception/total"] + planner["total"]
        return out
