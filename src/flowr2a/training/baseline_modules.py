"""The LightningModules of the baseline planners (Transfuser, Hydra-MDP, DiffusionDrive, iPad): each wires its plain
torch model (`flowr2a.models.<name>`) to Lightning with the same perception losses (`losses.perception`),
the same AdamW + warm-up-cosine schedule (`optim`) and the same data module as FlowR2A.

A baseline has one training stage: it trains for `epochs` (= stages.stage1_epochs) and `total_epochs` is
what the Trainer's max_epochs must be; FlowR2A's stage 2 does not apply. What a model needs from the data
(the vocabulary, the train split's human trajectories, the labels of the whole vocabulary) it takes from
`trainer.datamodule` (a DenseRewardDataModule) in `setup`, which Lightning calls after the data module's
own setup and before any loader is built; iPad keeps the data module to label its proposals online.
"""

from __future__ import annotations

import lightning as L
import torch

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig
from flowr2a.models.diffusiondrive import DiffusionDrive, DiffusionDriveConfig, kmeans_anchors
from flowr2a.models.hydra_mdp import (
    IMITATION,
    TERNARY,
    HydraMDP,
    HydraMDPConfig,
    check_inference_weights,
    imitation_target,
)
from flowr2a.models.ipad import IPad, IPadConfig
from flowr2a.models.perception_losses import PerceptionLossWeights, perception_losses
from flowr2a.models.transfuser import Transfuser, TransfuserConfig
from flowr2a.training.flowr2a_module import OptimConfig, warmup_cosine
from flowr2a.training.online_labels import label_online


class BaselineModule(L.LightningModule):
    """Built from plain dicts (the resolved config), which Lightning saves inside every checkpoint.
    Subclasses build `self.model` and implement `planner_losses(features, batch)`."""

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

    @property
    def total_epochs(self) -> int:
        """The Trainer's max_epochs: one stage only."""
        return self.epochs

    def apply_inference_knobs(self, model: dict) -> None:
        """Take the inference-time knobs of a `model` config node (e.g. a command line's) into a trained model."""

    def setup(self, stage: str) -> None:
        data = getattr(self.trainer, "datamodule", None)
        if data is not None:
            self.attach_data(data, fit=stage == "fit")
        elif stage == "fit":
            raise RuntimeError(
                f"{type(self).__name__} reads its data from trainer.datamodule: fit with datamodule="
            )

    def attach_data(self, data, fit: bool) -> None:
        """Take what the model needs from the DenseRewardDataModule `data` (set up); `fit`: before training."""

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

    def training_step(self, batch, batch_index):
        losses = self.losses(batch, "train")
        self._log(losses, "train", len(batch["scene_index"]))
        return losses["total"]

    def validation_step(self, batch, batch_index):
        self._log(self.losses(batch, "val"), "val", len(batch["scene_index"]))

    def _log(self, losses: dict[str, torch.Tensor], split: str, batch_size: int) -> None:
        self.log_dict({f"{split}/{k}": v for k, v in losses.items()}, batch_size=batch_size)
        self.log(f"{split}_loss", losses["total"], prog_bar=True, batch_size=batch_size)

    # ------------------------------------------------------------------------------ optimisation
    def configure_optimizers(self):
        optimiser = torch.optim.AdamW(
            self.parameters(), lr=self.optim.lr, weight_decay=self.optim.weight_decay
        )
        total = max(1, int(self.trainer.estimated_stepping_batches))  # max_epochs = total_epochs
        floor = self.optim.min_lr / self.optim.lr
        scheduler = torch.optim.lr_scheduler.LambdaLR(
            optimiser, lambda step: warmup_cosine(step, total, self.optim.warmup_fraction, floor)
        )
        return {"optimizer": optimiser, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}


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
        self.online_data = None  # the DenseRewardDataModule: scenes, scorer and pool of the online labels

    def attach_data(self, data, fit: bool) -> None:
        self.online_data = data

    def planner_losses(self, features, batch, split):
        if self.online_data is None:
            raise RuntimeError("IPadModule labels its proposals online: attach_data(datamodule) first")
        poses, tokens = self.model.refine(features)  # (B, K, P, 3) per decode, (B, K*P, D)
        n = self.model.cfg.labeled_scenes(len(tokens))  # the first n scenes of the shuffled batch
        scenes = self.online_data.scenes(split, batch["scene_index"][:n])
        labels = label_online(
            scenes, poses[-1][:n], self.online_data.scorer, self.online_data.scene_pool, self.model.cfg.labels
        )  # (n, K) each, ego_area (n, K, P, 2)
        logits = self.model.score(tokens[:n])
        return self.model.losses(poses, logits, labels, batch["target/human_poses"].float())
