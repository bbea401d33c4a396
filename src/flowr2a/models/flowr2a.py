"""FlowR2A: p(action | reward) with a perception encoder, a reward encoder, an x-prediction flow decoder and a
mode selector (paper §3). This module wires the parts; each lives in its own file.

Training (stage 1), per scene: inverse-density draws of (a, r) pairs from the vocabulary supervise the
decoder through the flow loss, a second draw supervises the selector, and the perception heads have their
auxiliary losses. Inference: N proposals from the imitation anchor under classifier-free reward guidance
toward r_high, then the selector picks one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig
from flowr2a.flow.euler_solver import sample
from flowr2a.flow.path import flow_loss, interpolate
from flowr2a.flow.trajectory_codec import TrajectoryCodec
from flowr2a.models.flow_decoder import FlowDecoder, FlowDecoderConfig, guided_decoder_fn
from flowr2a.models.perception import FEATURE_DERIVED, PerceptionConfig, PerceptionEncoder, SceneFeatures
from flowr2a.models.reward_encoder import SAMPLED, RewardEncoder, RewardEncoderConfig, RewardVariant
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.models.selector import ModeSelector, SelectorConfig, final_score


@dataclass(frozen=True)
class FlowR2AConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    reward_encoder: RewardEncoderConfig = field(default_factory=RewardEncoderConfig)
    decoder: FlowDecoderConfig = field(default_factory=FlowDecoderConfig)
    selector: SelectorConfig = field(default_factory=SelectorConfig)
    codec: TrajectoryCodec = field(default_factory=TrajectoryCodec)
    flow_min_denominator: float = 0.05  # the 1 - t clip of the velocity conversion, in the loss only
    ttc_time_cap: float = 1.5  # s: the simulator's ttc_time cap (conf: sim.ttc_time_horizon)

    @classmethod
    def from_dict(cls, data: dict | None, features: FeatureConfig) -> FlowR2AConfig:
        """Strictly from a Hydra node; the sizes that must agree between parts are derived, not repeated."""
        cfg = from_dict(cls, data or {}, "model")
        perception = PerceptionConfig.from_features(
            features, **{f.name: getattr(cfg.perception, f.name) for f in dataclasses.fields(cfg.perception)
                         if f.name not in FEATURE_DERIVED}
        )  # fmt: skip
        grid = features.inputs.grid
        d_bev = perception.d_model + perception.bev_channels
        return dataclasses.replace(
            cfg,
            perception=perception,
            decoder=dataclasses.replace(
                cfg.decoder,
                d_cond=cfg.reward_encoder.cond_dim,
                d_context=perception.d_model,
                num_waypoints=perception.num_poses,
            ),
            selector=dataclasses.replace(
                cfg.selector,
                d_context=perception.d_model,
                d_bev=d_bev,
                num_waypoints=perception.num_poses,
                x_range=grid.x_range,
                y_range=grid.y_range,
            ),
        )


class FlowR2A(nn.Module):
    def __init__(self, cfg: FlowR2AConfig, variant: RewardVariant):
        super().__init__()
        self.cfg, self.variant = cfg, variant
        self.perception = PerceptionEncoder(cfg.perception)
        self.reward_encoder = RewardEncoder(variant, cfg.reward_encoder)
        self.decoder = FlowDecoder(cfg.decoder)
        self.selector = ModeSelector(cfg.selector)

    def encode_scene(self, batch: dict[str, Tensor]) -> SceneFeatures:
        return self.perception(batch["input/bev_input"], batch["input/ego_status"], batch["input/command"])

    # ------------------------------------------------------------------------------------ training
    def decoder_loss(self, features: SceneFeatures, batch: dict[str, Tensor], sigma: float) -> Tensor:
        """The flow loss of the decoder's (a, r) draw: x-prediction from z_t = t x + (1 - t) eps."""
        x = self.cfg.codec.encode(batch["decoder/trajectory"])  # (B, n, 8, 4)
        rewards = {name: batch[f"decoder/{name}"] for name in self.reward_encoder.names}
        # 1. Label smoothing on the continuous rewards (training only), then the CFG dropout modes.
        rewards = self.reward_encoder.add_noise(rewards, sigma)
        drop = self.reward_encoder.sample_drop_mask(x.shape[:2], device=x.device)  # (B, n, R)
        # 2. A point of the probability path and the decoder's clean-trajectory estimate.
        t = torch.rand(x.shape[:2], device=x.device)  # (B, n)
        return self._flow_loss(features, x, self.reward_encoder(rewards, drop), t, torch.randn_like(x))

    def condition_use(
        self,
        features: SceneFeatures,
        batch: dict[str, Tensor],
        generator: torch.Generator,
        min_denominator: float | None = None,
    ) -> dict[str, Tensor]:
        """How much the decoder uses its condition: the flow loss of the (a, r) draw given every reward and
        given none (all null), at the same path points (drawn from `generator`, so that measuring leaves the
        global random stream, and so training, unchanged). A decoder that ignores r scores them equal.
        `min_denominator`: the loss's 1 - t clip (default: the model's own), fixed to compare models."""
        x = self.cfg.codec.encode(batch["decoder/trajectory"])  # (B, n, 8, 4)
        rewards = {name: batch[f"decoder/{name}"] for name in self.reward_encoder.names}
        t = torch.rand(x.shape[:2], generator=generator, device=generator.device).to(x.device)  # (B, n)
        eps = torch.randn(x.shape, generator=generator, device=generator.device).to(x.device)
        given = torch.zeros((*x.shape[:2], len(self.reward_encoder.names)), dtype=torch.bool, device=x.device)
        losses = {
            name: self._flow_loss(features, x, self.reward_encoder(rewards, mask), t, eps, min_denominator)
            for name, mask in (("flow_given_r", given), ("flow_null_r", ~given))
        }
        return {**losses, "condition_gain": 1 - losses["flow_given_r"] / losses["flow_null_r"]}

    def _flow_loss(self, features: SceneFeatures, x: Tensor, cond: Tensor, t: Tensor, eps: Tensor,
                   min_denominator: float | None = None) -> Tensor:  # fmt: skip
        x_pred = self.decoder(interpolate(x, eps, t), t, cond, features.context, features.agents)
        clip = self.cfg.flow_min_denominator if min_denominator is None else min_denominator
        return flow_loss(x_pred, x, eps, t, clip)

    def score_trajectories(self, features: SceneFeatures, trajectories: Tensor) -> dict[str, Tensor]:
        """Selector predictions for (B, P, 8, 3) ego-frame trajectories."""
        return self.selector(trajectories, features.context, features.agents, features.bev_features)

    # ----------------------------------------------------------------------------------- inference
    def guided_rewards(
        self,
        target_score: Tensor,
        guided: tuple[str, ...],
        requested: Mapping[str, float | Tensor] | None = None,
    ) -> tuple[dict[str, Tensor], Tensor]:
        """r_high for (B, N) proposals and the null mask that keeps only the `guided` rewards: each guided
        reward asks for its spec's target (a "sampled" one for the (B, N) target scores); the others are
        nulled, so any valid value serves for them. `requested` asks named rewards for other values (a number
        for every entry, or an array of the spec's shape), guided whether listed in `guided` or not: the
        conditioning-fidelity sweeps."""
        self.variant.check_guided(guided)
        requested = dict(requested or {})
        unknown = sorted(set(requested) - set(self.variant.names))
        if unknown:
            raise ValueError(f"requested rewards {unknown} are not in reward variant {self.variant.name!r} "
                             f"{list(self.variant.names)}")  # fmt: skip
        values = {}
        for spec in self.variant.specs:
            full = (*target_score.shape, *spec.shape)
            if spec.name not in requested and spec.target == SAMPLED:
                score = target_score.reshape(*target_score.shape, *[1] * len(spec.shape))  # (B, N, 1...)
                values[spec.name] = score.expand(full)
            else:
                fill = requested.get(spec.name, 0.0 if spec.target is None else spec.target)
                fill = torch.as_tensor(fill, dtype=torch.float32, device=target_score.device)
                values[spec.name] = fill.expand(full)  # a number, or an array of spec.shape
        keep = [name for name in self.reward_encoder.names if name in guided or name in requested]
        return values, self.reward_encoder.null_mask_for(keep, target_score.shape).to(target_score.device)

    def guidance_conditions(
        self,
        target_score: Tensor,
        guided: tuple[str, ...],
        requested: Mapping[str, float | Tensor] | None = None,
    ) -> tuple[Tensor, Tensor]:
        """The reward encoder's r_high and null conditions (B, N, C) each, for (B, N) target scores."""
        rewards, keep_mask = self.guided_rewards(target_score, guided, requested)
        return self.reward_encoder(rewards, keep_mask), self.reward_encoder(
            rewards, torch.ones_like(keep_mask)
        )

    def denoise(
        self,
        features: SceneFeatures,
        conditions: tuple[Tensor, Tensor],
        t_init: Tensor,
        sampling: SamplingConfig,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Guided anchored Euler sampling: (B, N) t_init -> proposals (B, N, 8, 3) in the ego frame."""
        decoder_fn = guided_decoder_fn(self.decoder, *conditions, features.context, features.agents)
        anchor = self.cfg.codec.encode(features.anchor)  # (B, 8, 4)
        z = sample(
            decoder_fn, anchor, t_init.to(anchor.device), sampling.num_steps, sampling.cfg_scale, generator
        )
        return self.cfg.codec.decode(z)  # (B, N, 8, 3)

    def selection_scores(
        self, features: SceneFeatures, proposals: Tensor, weights: dict[str, float]
    ) -> Tensor:
        """The selector's final score (B, N) of each proposal under the aggregation `weights` (the pick is
        its argmax); the weights are an inference knob (`sampling.score_weights`), not part of the model."""
        return final_score(self.score_trajectories(features, proposals), weights)

    @torch.no_grad()
    def sample_proposals(
        self,
        features: SceneFeatures,
        sampling: SamplingConfig,
        generator: torch.Generator | None = None,
        requested: Mapping[str, float | Tensor] | None = None,
        step=lambda name, fn: fn(),
    ) -> Tensor:
        """N proposals (B, N, 8, 3) from the anchor under reward guidance, each with its own r_high, t_init
        (`requested`: see `guided_rewards`); `step(name, fn)` runs the reward encoder and the denoising
        (`timed_plan` times them)."""
        target_score, t_init = sampling.draw_controls(features.anchor.shape[0], generator)  # (B, N) each
        target_score = target_score.to(features.anchor.device)
        conditions = step(
            "reward_encoder", lambda: self.guidance_conditions(target_score, sampling.guided_rewards, requested)
        )
        return step("denoising", lambda: self.denoise(features, conditions, t_init, sampling, generator))

    @torch.no_grad()
    def propose(
        self, features: SceneFeatures, sampling: SamplingConfig, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """N proposals (B, N, 8, 3) and their selector scores (B, N)."""
        proposals = self.sample_proposals(features, sampling, generator)
        return proposals, self.selection_scores(features, proposals, sampling.score_weights)

    # The paper's Table 7 breakdown of planning one scene.
    LATENCY_STEPS = ("perception", "reward_encoder", "denoising", "selector")

    @torch.no_grad()
    def timed_plan(self, batch: dict[str, Tensor], sampling: SamplingConfig, step) -> None:
        """The steps of `propose` from the batch, one `step(name, fn)` per LATENCY_STEPS entry."""
        features = step("perception", lambda: self.encode_scene(batch))
        proposals = self.sample_proposals(features, sampling, step=step)  # reward encoder, denoising
        step("selector", lambda: self.selection_scores(features, proposals, sampling.score_weights))
