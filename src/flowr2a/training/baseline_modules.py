"""The LightningModules of the baseline planners (Transfuser, Hydra-MDP, DiffusionDrive, iPad): each wires its plain
torch model (`flowr2a.models.<name>`) to the planners' base (`PlannerModule`: steps, logging, AdamW +
warm-up-cosine from `optim`, the data module's data) with the same perception losses as FlowR2A
(`losses.perception`) and its own planner losses.

A baseline has one training stage: it trains for `epochs` (= stages.stage1_epochs) and `total_epochs` is
what the Trainer's max_epochs must be; FlowR2A's stage 2 does not apply. What a model needs from the data
(the vocabulary, the train split's human trajectories, the labels of the whole vocabulary) it takes in
`attach_data`; iPad labels its proposals online through the base's `OnlineLabeler`.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig

from flowr2a.config_utils import from_dict, plain
from flowr2a.data.features import FeatureConfig
from flowr2a.data.kmeans import kmeans_anchors
from flowr2a.data.label_schema import TERNARY
from flowr2a.models.diffusiondrive import DiffusionDrive, DiffusionDriveConfig
from flowr2a.models.hydra_mdp import (
    IMITATION,
    HydraMDP,
    HydraMDPConfig,
    check_inference_weights,
    imitation_target,
)
from flowr2a.models.ipad import IPad, IPadConfig
from flowr2a.models.perception_losses import PerceptionLossWeights, perception_losses
from flowr2a.models.transfuser import Transfuser, TransfuserConfig
from flowr2a.training.planner_module import OptimConfig, PlannerModule


class BaselineModule(PlannerModule):
    """Built from plain dicts (the resolved config), which Lightning saves inside every checkpoint.
    Subclasses build `self.model` and implement `planner_losses(features, batch, split)`."""

    def __init__(
        self, model: dict, features: dict, vocab: dict, perception_losses: dict, optim: dict, epochs: int
    ):
        super().__init__()
        if epochs < 1:
            raise ValueError(f"stages.stage1_epochs={epochs} must be >= 1 (a baseline's training epochs)")
        self.save_hyperparameters()  # `vocab` also lets evaluation refuse a checkpoint on another vocabulary
        self.features_cfg = FeatureConfig.from_dict(features)
        self.perception_weights = from_dict(PerceptionLossWeights, perception_losses, "losses.perception")
        self.optim = from_dict(OptimConfig, optim, "optim")
        self.epochs = epochs

    @classmethod
    def from_config(cls, cfg: DictConfig) -> BaselineModule:
        """From its model node, the shared perception-loss weights and optimiser, and stage 1's epochs."""
        model = plain(cfg, "model")
        model.pop("kind", None)
        return cls(
            model=model,
            features=plain(cfg, "features"),
            vocab=plain(cfg, "vocab"),
            perception_losses=plain(cfg, "losses")["perception"],
            optim=plain(cfg, "optim"),
            epochs=int(cfg.stages.stage1_epochs),
        )

    @property
    def total_epochs(self) -> int:
        """The Trainer's max_epochs: one stage only."""
        return self.epochs

    def setup(self, stage: str) -> None:
        if stage == "fit" and getattr(self.trainer, "datamodule", None) is None:
            raise RuntimeError(
                f"{type(self).__name__} reads its data from trainer.datamodule: fit with datamodule="
            )
        super().setup(stage)

    # ----------------------------------------------------------------------------------- losses
    def planner_losses(self, features, batch: dict[str, torch.Tensor], split: str) -> dict[str, torch.Tensor]:
        """The planner's own loss terms on a batch of `split`, with their weighted sum under `total`."""
        raise NotImplementedError

    def losses(self, batch: dict[str, torch.Tensor], split: str = "train") -> dict[str, torch.Tensor]:
        features = self.model.encode_scene(batch)
        out = {
            f"perception/{k}": v
            for k, v in perception_losses(features, batch, self.perception_weights).items()
        }
        planner = self.planner_losses(features, batch, split)
        out.update({f"planner/{k}": v for k, v in planner.items()})
        out["total"] = out["perception/total"] + planner["total"]
        return out


class TransfuserModule(BaselineModule):
    """Transfuser: the perception losses alone (its trajectory is the imitation head, L1 at
    `losses.perception.imitation`)."""

    def __init__(
        self, model: dict, features: dict, vocab: dict, perception_losses: dict, optim: dict, epochs: int
    ):
        super().__init__(model, features, vocab, perception_losses, optim, epochs)
        self.model = Transfuser(TransfuserConfig.from_dict(model, self.features_cfg))

    def planner_losses(self, features, batch, split):
        return {"total": features.anchor.new_zeros(())}


class HydraMDPModule(BaselineModule):
    """Hydra-MDP: per-head BCE against the labels of the whole vocabulary (`vocab/<metric>`), weighted by
    `model.score_heads`, plus the imitation cross-entropy."""

    def __init__(
        self, model: dict, features: dict, vocab: dict, perception_losses: dict, optim: dict, epochs: int
    ):
        super().__init__(model, features, vocab, perception_losses, optim, epochs)
        self.model = HydraMDP(HydraMDPConfig.from_dict(model, self.features_cfg, int(vocab["size"])))

    def attach_data(self, data, fit: bool) -> None:
        super().attach_data(data, fit)
        if fit:  # a resumed fit gets the checkpoint's (equal) vocabulary right after this
            self.model.set_vocabulary(torch.from_numpy(data.vocabulary_poses()).to(self.device))
        data.serve_vocab_labels(tuple(self.model.cfg.score_heads))  # the losses read every entry's labels

    def apply_inference_knobs(self, model: dict) -> None:
        weights = model.get("inference_weights")
        if weights is not None:
            check_inference_weights(weights, tuple(self.model.cfg.score_heads))
            self.model.set_inference_weights(weights)

    def planner_losses(self, features, batch, split):
        cfg = self.model.cfg
        num_vocab = cfg.num_vocab
        entries = None  # the whole vocabulary, or GTRS-Dense's random share of it per step
        if self.training and cfg.train_vocab_fraction < 1:
            count = max(1, round(cfg.train_vocab_fraction * num_vocab))
            entries = torch.randperm(num_vocab, device=self.device)[:count]  # (V',)
        logits = self.model.score_vocabulary(features, entries)  # (B, V') each
        out = {}
        for name, _weight in cfg.score_heads.items():
            label = batch[f"vocab/{name}"].float()  # (B, V)
            label = label if entries is None else label[:, entries]
            target = (label == 1.0).float() if name in TERNARY else label  # 0.5 -> 0 (GTRS)
            out[name] = torch.nn.functional.binary_cross_entropy_with_logits(logits[name], target)
        poses = self.model.vocabulary if entries is None else self.model.vocabulary[entries]
        target = imitation_target(
            poses, batch["target/human_poses"].float(), cfg.imitation_temperature
        )  # (B, V')
        out[IMITATION] = -(target * logits[IMITATION].log_softmax(dim=-1)).sum(-1).mean()
        out["total"] = cfg.imitation_weight * out[IMITATION] + sum(
            w * out[k] for k, w in cfg.score_heads.items()
        )
        return out


class DiffusionDriveModule(BaselineModule):
    """DiffusionDrive: the winner-takes-all L1 + focal classification loss, summed over the cascade."""

    def __init__(
        self, model: dict, features: dict, vocab: dict, perception_losses: dict, optim: dict, epochs: int
    ):
        super().__init__(model, features, vocab, perception_losses, optim, epochs)
        self.model = DiffusionDrive(DiffusionDriveConfig.from_dict(model, self.features_cfg))

    def attach_data(self, data, fit: bool) -> None:
        super().attach_data(data, fit)
        if fit and not bool(self.model.anchors_set):  # a resumed fit gets the checkpoint's anchors after this
            cfg = self.model.cfg
            humans = data.human_trajectories("train")  # (N, 8, 3)
            anchors = kmeans_anchors(humans, cfg.num_anchors, cfg.kmeans_iterations, cfg.kmeans_seed)
            self.model.set_anchors(torch.from_numpy(anchors).to(self.device))

    def apply_inference_knobs(self, model: dict) -> None:
        knobs = {k: model[k] for k in ("inference_noise_timestep", "inference_timesteps") if k in model}
        if knobs:
            self.model.set_inference_steps(**knobs)

    def planner_losses(self, features, batch, split):
        predictions = self.model.training_predictions(features)
        return self.model.losses(predictions, batch["target/human_poses"].float())


class IPadModule(BaselineModule):
    """iPad: the refinement's winner-takes-all L1 plus its scorer's BCE against online labels of its own
    final proposals, simulated by our scorer on the batch's scenes (`flowr2a.models.ipad`)."""

    def __init__(
        self, model: dict, features: dict, vocab: dict, perception_losses: dict, optim: dict, epochs: int
    ):
        super().__init__(model, features, vocab, perception_losses, optim, epochs)
        self.model = IPad(IPadConfig.from_dict(model, self.features_cfg))

    def planner_losses(self, features, batch, split):
        labeler = self.online_labeler()
        poses, tokens = self.model.refine(features)  # (B, K, P, 3) per decode, (B, K*P, D)
        n = self.model.cfg.labeled_scenes(len(tokens))  # the first n scenes of the shuffled batch
        labels = labeler.label(
            split, batch["scene_index"][:n], poses[-1][:n], self.model.cfg.labels
        )  # (n, K) each, ego_area (n, K, P, 2)
        logits = self.model.score(tokens[:n])
        return self.model.losses(poses, logits, labels, batch["target/human_poses"].float())
