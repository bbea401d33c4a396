"""DiffusionDrive, the anchor-based planner (docs/method.md §6.3, `TrajectoryHead` of hustvl/DiffusionDrive;
paper Tables 1 and 3).

Anchors: K k-means centres of the training split's human trajectories (`flowr2a.data.kmeans.kmeans_anchors`,
xy clustered as DiffusionDrive does, headings averaged on the circle), computed when training starts and
kept in a persistent buffer, so they travel inside the checkpoint.

Training, per scene:
  1. Truncated diffusion: t ~ U{0 .. train_max_timestep - 1} of a DDPM schedule of num_train_timesteps
     (scaled-linear betas); the anchors' xy, normalised onto [-range, range], are noised to step t,
     clamped, and denormalised. Only a small fraction of the schedule is used, so every mode stays near
     its anchor.
  2. One query per noisy anchor: a sine embedding of its waypoints and an MLP.
  3. A cascade of decoder layers; each one
     a. samples the BEV feature map at the mode's current waypoints and mixes the samples with weights
        predicted from the query,
     b. cross-attends to the agent tokens, then to the ego (trajectory) query,
     c. applies an FFN, then the time modulation q (1 + scale) + shift from the step's embedding,
     d. predicts per mode a classification logit and the poses: an xy offset added to the layer's input
        waypoints, heading tanh * pi.
     The next layer samples at this layer's predicted xy (detached).
  4. Loss, per layer, summed: winner-takes-all. The positive mode is the anchor nearest (mean L2 over the
     waypoints' xy) to the human trajectory; sigmoid focal loss on the one-hot classification and L1 on
     the positive mode's poses (`trajectory_losses`).
Inference: the anchors noised lightly (inference_noise_timestep), then one decoder pass per entry of
inference_timesteps with a DDIM step (eta = 0) between passes; the last pass's poses and logits are the
K proposals and their scores; the output is the highest-scored mode.

Not copied from the reference: its second layer receives the initial query feature rather than the first
layer's output (here the cascade passes the feature on); its FFN has no residual (here it does); its DDIM
schedule runs with set_timesteps(1000), so "10 -> 0" in fact steps 10 -> 9 and stops at 0 (here the step goes
to the next listed timestep); the BEV value is a per-sample Linear rather than a 3x3 conv over the whole
map (the map costs the most at 64 x 64 and only K x 8 samples are read).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig
from flowr2a.data.kmeans import kmeans_anchors
from flowr2a.flow.trajectory_codec import TrajectoryCodec
from flowr2a.models.embeddings import PoseEmbedding, sinusoidal_embedding
from flowr2a.models.perception import POSE_DIMS, PerceptionConfig, PerceptionEncoder, SceneFeatures
from flowr2a.models.planner import BaselinePlanner
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.models.selector import waypoint_grid

TIME_MAX_PERIOD = 10_000.0  # longest period of the diffusion step's sinusoid (the DDPM time embedding)


@dataclass(frozen=True)
class DiffusionDriveConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    num_poses: int = 8
    # anchors: k-means of the training human trajectories
    num_anchors: int = 20
    kmeans_iterations: int = 30
    kmeans_seed: int = 0
    # decoder
    d_model: int = 64
    num_layers: int = 2  # cascade depth
    num_heads: int = 4
    ffn_dim: int = 256
    dropout: float = 0.0
    pose_frequencies: int = 8  # sine frequencies per coordinate of the query embedding
    d_time: int = 64  # sinusoidal embedding width of the integer diffusion step
    cls_prior: float = 0.01  # the classification bias starts at logit(cls_prior)
    # truncated diffusion (DDPM step indices: larger means noisier)
    num_train_timesteps: int = 1000
    beta_start: float = 1e-4
    beta_end: float = 0.02
    train_max_timestep: int = 50  # training noises to t ~ U{0 .. train_max_timestep - 1}
    inference_noise_timestep: int = 8  # the anchors' noise at inference
    inference_timesteps: tuple[int, ...] = (10, 0)  # the step labels of the decoder passes
    codec: TrajectoryCodec = field(default_factory=lambda: TrajectoryCodec(range=1.0))  # xy onto [-1, 1]
    # losses
    classification_weight: float = 10.0
    regression_weight: float = 8.0
    trajectory_weight: float = 12.0
    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    # extent of the BEV feature map (derived from features.inputs.grid)
    x_range: tuple[float, float] = (-16.0, 48.0)
    y_range: tuple[float, float] = (-32.0, 32.0)

    def __post_init__(self):
        if self.num_anchors < 1 or self.num_layers < 1 or self.d_model % self.num_heads:
            raise ValueError(
                f"model.num_anchors={self.num_anchors} and model.num_layers={self.num_layers} must be >= 1, "
                f"model.d_model={self.d_model} divisible by model.num_heads={self.num_heads}"
            )
        T = self.num_train_timesteps
        if not 0 < self.beta_start <= self.beta_end < 1:
            raise ValueError(
                f"model.beta_start={self.beta_start}, beta_end={self.beta_end}: need 0 < start <= end < 1"
            )
        if not 1 <= self.train_max_timestep <= T or not 0 <= self.inference_noise_timestep < T:
            raise ValueError(
                f"model.train_max_timestep={self.train_max_timestep} must be in [1, {T}] and "
                f"model.inference_noise_timestep={self.inference_noise_timestep} in [0, {T})"
            )
        steps = self.inference_timesteps
        if not steps or any(not 0 <= s < T for s in steps) or list(steps) != sorted(set(steps), reverse=True):
            raise ValueError(
                f"model.inference_timesteps={list(steps)} must be distinct, decreasing and in [0, {T})"
            )
        if not 0 < self.cls_prior < 1:
            raise ValueError(f"model.cls_prior={self.cls_prior} is a probability in (0, 1)")

    @classmethod
    def from_dict(cls, data: dict | None, features: FeatureConfig) -> DiffusionDriveConfig:
        data = dict(data or {})
        perception = PerceptionConfig.from_model_config(
            data.pop("perception", None), features, "model.perception"
        )
        cfg = from_dict(cls, data, "model")
        grid = features.inputs.grid
        return dataclasses.replace(
            cfg,
            perception=perception,
            num_poses=perception.num_poses,
            x_range=grid.x_range,
            y_range=grid.y_range,
        )


# ============================================================================================= losses
def positive_modes(anchors: Tensor, human: Tensor) -> Tensor:
    """Winner-takes-all assignment: (K, P, 3), (B, P, 3) -> (B,) the anchor nearest the human trajectory
    by the mean L2 distance of the waypoints' xy (anchors, not predictions, as DiffusionDrive)."""
    distance = (anchors[None, ..., :2] - human[:, None, :, :2]).norm(dim=-1).mean(-1)  # (B, K)
    return distance.argmin(dim=-1)


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, alpha: float, gamma: float) -> Tensor:
    """Mean focal loss (Lin et al.): the easy negatives of the K - 1 modes weigh little."""
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    alpha_t = alpha * targets + (1 - alpha) * (1 - targets)
    return (alpha_t * ce * (1 - p_t) ** gamma).mean()


def trajectory_losses(
    predictions: list[tuple[Tensor, Tensor]], anchors: Tensor, human: Tensor, cfg: DiffusionDriveConfig
) -> dict[str, Tensor]:
    """`classification` and `regression` (summed over the cascade's layers) and the weighted `total`.

    predictions: per layer, poses (B, K, P, 3) and logits (B, K); anchors (K, P, 3); human (B, P, 3)."""
    positive = positive_modes(anchors, human)  # (B,)
    one_hot = F.one_hot(positive, anchors.shape[0]).float()  # (B, K)
    rows = torch.arange(len(positive), device=positive.device)
    classification = regression = human.new_zeros(())
    for poses, logits in predictions:
        classification = classification + sigmoid_focal_loss(
            logits, one_hot, cfg.focal_alpha, cfg.focal_gamma
        )
        regression = regression + F.l1_loss(poses[rows, positive], human)  # the positive mode only
    total = cfg.trajectory_weight * (
        cfg.classification_weight * classification + cfg.regression_weight * regression
    )
    return {"classification": classification, "regression": regression, "total": total}


# ============================================================================================== model
class CascadeLayer(nn.Module):
    def __init__(self, cfg: DiffusionDriveConfig):
        super().__init__()
        d, h, p = cfg.d_model, cfg.num_heads, cfg.dropout
        self.cfg = cfg
        self.point_weights = nn.Linear(d, cfg.num_poses)
        self.bev_value, self.bev_out = nn.Linear(d, d), nn.Linear(d, d)
        self.agent_attention = nn.MultiheadAttention(d, h, dropout=p, batch_first=True)
        self.ego_attention = nn.MultiheadAttention(d, h, dropout=p, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(d, cfg.ffn_dim), nn.ReLU(inplace=True), nn.Linear(cfg.ffn_dim, d))
        self.norm_agents, self.norm_ego, self.norm_ffn = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop = nn.Dropout(p)
        self.modulation = nn.Sequential(nn.Mish(), nn.Linear(d, 2 * d))
        self.cls_head = nn.Sequential(
            nn.Linear(d, d),
            nn.ReLU(),
            nn.LayerNorm(d),
            nn.Linear(d, d),
            nn.ReLU(),
            nn.LayerNorm(d),
            nn.Linear(d, 1),
        )
        nn.init.constant_(self.cls_head[-1].bias, -math.log((1 - cfg.cls_prior) / cfg.cls_prior))
        self.reg_head = nn.Sequential(
            nn.Linear(d, d), nn.ReLU(), nn.Linear(d, d), nn.ReLU(), nn.Linear(d, cfg.num_poses * POSE_DIMS)
        )

    def forward(
        self, q: Tensor, waypoints: Tensor, bev: Tensor, agents: Tensor, ego: Tensor, time: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        # q (B, K, D); waypoints (B, K, P, 2) m; bev (B, D, Hf, Wf); agents (B, A, D); ego (B, 1, D); time (B, D)
        B, K, P = waypoints.shape[:3]
        # a. BEV samples at the waypoints, mixed with query-predicted weights (zeros off the map)
        grid = waypoint_grid(waypoints, self.cfg.x_range, self.cfg.y_range)  # (B, K, P, 2)
        samples = F.grid_sample(bev, grid, padding_mode="zeros", align_corners=False).permute(
            0, 2, 3, 1
        )  # (B, K, P, D)
        weights = self.point_weights(q).softmax(dim=-1)  # (B, K, P)
        q = q + self.drop(self.bev_out((weights[..., None] * self.bev_value(samples)).sum(-2)))
        # b. agents, then the ego query
        q = self.norm_agents(q + self.drop(self.agent_attention(q, agents, agents, need_weights=False)[0]))
        q = self.norm_ego(q + self.drop(self.ego_attention(q, ego, ego, need_weights=False)[0]))
        # c. FFN, then the step's modulation
        q = self.norm_ffn(q + self.drop(self.ffn(q)))
        scale, shift = self.modulation(time)[:, None].chunk(2, dim=-1)  # (B, 1, D) each
        q = q * (1 + scale) + shift
        # d. per-mode heads
        logits = self.cls_head(q).squeeze(-1)  # (B, K)
        raw = self.reg_head(q).view(B, K, P, POSE_DIMS)
        poses = torch.cat([waypoints + raw[..., :2], raw[..., 2:].tanh() * math.pi], dim=-1)  # (B, K, P, 3)
        return q, poses, logits


class DiffusionDrive(BaselinePlanner):
    PLAN_STEP = "denoising"  # noise + every decoder pass

    def __init__(self, cfg: DiffusionDriveConfig):
        super().__init__()
        self.cfg = cfg
        self.perception = PerceptionEncoder(cfg.perception)
        # Set from the train split when training starts (`set_anchors`); persistent: saved in checkpoints.
        self.register_buffer("anchors", torch.zeros(cfg.num_anchors, cfg.num_poses, POSE_DIMS))
        self.register_buffer("anchors_set", torch.tensor(False))
        betas = (
            torch.linspace(cfg.beta_start**0.5, cfg.beta_end**0.5, cfg.num_train_timesteps) ** 2
        )  # scaled linear
        self.register_buffer("alphas_cumprod", torch.cumprod(1 - betas, dim=0), persistent=False)  # (T,)
        d, d_ctx = cfg.d_model, cfg.perception.d_model
        self.bev_proj = nn.Sequential(
            nn.Conv2d(d_ctx + cfg.perception.bev_channels, d, 1), nn.ReLU(inplace=True)
        )
        self.agent_proj = nn.Linear(d_ctx, d) if d_ctx != d else nn.Identity()
        self.ego_proj = nn.Linear(d_ctx, d) if d_ctx != d else nn.Identity()
        self.query_embed = PoseEmbedding(  # a mode's normalised xy waypoints as one token, no heading
            cfg.pose_frequencies, cfg.d_model, num_waypoints=cfg.num_poses, coord_scale=1.0, clamp=False,
            heading=False, per_coordinate=True, layer_norm=True,
        )  # fmt: skip
        self.time_embed = nn.Sequential(
            nn.Linear(cfg.d_time, cfg.ffn_dim), nn.Mish(), nn.Linear(cfg.ffn_dim, d)
        )
        self.layers = nn.ModuleList(CascadeLayer(cfg) for _ in range(cfg.num_layers))

    @classmethod
    def from_config(cls, model: dict, features: FeatureConfig, vocab: dict) -> DiffusionDrive:
        return cls(DiffusionDriveConfig.from_dict(model, features))

    def take_data(self, data, fit: bool) -> None:
        if fit and not bool(self.anchors_set):  # a resumed fit gets the checkpoint's anchors after this
            cfg = self.cfg
            humans = data.human_trajectories("train")  # (N, 8, 3)
            anchors = kmeans_anchors(humans, cfg.num_anchors, cfg.kmeans_iterations, cfg.kmeans_seed)
            self.set_anchors(torch.from_numpy(anchors).to(self.anchors.device))

    def apply_inference_knobs(self, model: dict) -> None:
        if model:  # its registry entry's keys: inference_noise_timestep, inference_timesteps
            self.set_inference_steps(**model)

    def planner_losses(self, features, batch, split, online) -> dict[str, Tensor]:
        """The winner-takes-all L1 + focal classification loss, summed over the cascade."""
        return self.losses(self.training_predictions(features), batch["target/human_poses"].float())

    def set_anchors(self, anchors: Tensor) -> None:
        if tuple(anchors.shape) != tuple(self.anchors.shape):
            raise ValueError(f"anchors of shape {tuple(anchors.shape)}; expected {tuple(self.anchors.shape)}")
        self.anchors.copy_(anchors)
        self.anchors_set.fill_(True)

    def set_inference_steps(
        self, inference_noise_timestep: int | None = None, inference_timesteps=None
    ) -> None:
        """Other inference noise and decoder passes for a trained model (inference-time knobs; checked)."""
        cfg = self.cfg
        self.cfg = dataclasses.replace(
            cfg,
            inference_noise_timestep=int(cfg.inference_noise_timestep if inference_noise_timestep is None
                                         else inference_noise_timestep),
            inference_timesteps=tuple(int(t) for t in (inference_timesteps or cfg.inference_timesteps)),
        )  # fmt: skip

    # ------------------------------------------------------------------------ normalised xy, noise
    def _normalise(self, xy: Tensor) -> Tensor:
        return self.cfg.codec.encode(torch.cat([xy, torch.zeros_like(xy[..., :1])], -1))[..., :2]

    def _denormalise(self, xy: Tensor) -> Tensor:
        heading = torch.stack([torch.zeros_like(xy[..., 0]), torch.ones_like(xy[..., 0])], -1)  # sin 0, cos 0
        return self.cfg.codec.decode(torch.cat([xy, heading], -1))[..., :2]

    def noisy_anchors(self, t: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """The anchors' xy noised to step t (B,): (B, K, P, 2) metres, clamped to the normalised range."""
        if not bool(self.anchors_set):
            raise RuntimeError("DiffusionDrive's anchors were never set (set_anchors before training)")
        x0 = self._normalise(self.anchors[..., :2])[None]  # (1, K, P, 2)
        eps = torch.randn((len(t), *x0.shape[1:]), generator=generator).to(x0.device)  # (B, K, P, 2)
        abar = self.alphas_cumprod[t].view(-1, 1, 1, 1)  # (B, 1, 1, 1)
        x_t = abar.sqrt() * x0 + (1 - abar).sqrt() * eps
        return self._denormalise(x_t.clamp(-self.cfg.codec.range, self.cfg.codec.range))

    # ------------------------------------------------------------------------------------- decoder
    def decode(self, features: SceneFeatures, waypoints: Tensor, t: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Per cascade layer, poses (B, K, P, 3) and logits (B, K) from noisy waypoints (B, K, P, 2) at step t (B,)."""
        bev = self.bev_proj(features.bev_features)  # (B, D, Hf, Wf)
        agents = self.agent_proj(features.agents)  # (B, A, D)
        ego = self.ego_proj(features.ego_query)[:, None]  # (B, 1, D)
        steps = sinusoidal_embedding(t, self.cfg.d_time, max_period=TIME_MAX_PERIOD, cos_first=False)
        time = self.time_embed(steps)  # (B, d_time) -> (B, D)
        q = self.query_embed(self._normalise(waypoints))  # (B, K, D)
        out = []
        for layer in self.layers:
            q, poses, logits = layer(q, waypoints, bev, agents, ego, time)
            out.append((poses, logits))
            waypoints = poses[..., :2].detach()  # the next layer refines this layer's prediction
        return out

    def training_predictions(
        self, features: SceneFeatures, generator: torch.Generator | None = None
    ) -> list[tuple[Tensor, Tensor]]:
        """Step 1 (truncated noise, t ~ U{0 .. train_max_timestep - 1}) and the decoder's per-layer outputs."""
        B = features.anchor.shape[0]
        t = torch.randint(0, self.cfg.train_max_timestep, (B,), generator=generator).to(self.anchors.device)
        return self.decode(features, self.noisy_anchors(t, generator), t)

    def losses(self, predictions: list[tuple[Tensor, Tensor]], human: Tensor) -> dict[str, Tensor]:
        return trajectory_losses(predictions, self.anchors, human, self.cfg)

    # ----------------------------------------------------------------------------------- inference
    def _ddim_step(self, x: Tensor, x0: Tensor, t: int, t_next: int) -> Tensor:
        """Deterministic DDIM from step t to t_next (normalised xy, (B, K, P, 2))."""
        abar, abar_next = self.alphas_cumprod[t], self.alphas_cumprod[t_next]
        eps = (x - abar.sqrt() * x0) / (1 - abar).sqrt()
        return abar_next.sqrt() * x0 + (1 - abar_next).sqrt() * eps

    @torch.no_grad()
    def denoise(
        self, features: SceneFeatures, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """The K modes (B, K, P, 3) and their logits (B, K) from lightly noised anchors."""
        B = features.anchor.shape[0]
        device = self.anchors.device
        steps = self.cfg.inference_timesteps
        noise_step = torch.full((B,), self.cfg.inference_noise_timestep, device=device)
        x = self._normalise(self.noisy_anchors(noise_step, generator))  # (B, K, P, 2)
        for i, t in enumerate(steps):
            poses, logits = self.decode(features, self._denormalise(x), torch.full((B,), t, device=device))[
                -1
            ]
            if i + 1 < len(steps):
                x = self._ddim_step(x, self._normalise(poses[..., :2]), t, steps[i + 1])
        return poses, logits

    @torch.no_grad()
    def propose(
        self, features: SceneFeatures, sampling: SamplingConfig, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """All K modes (B, K, 8, 3), in anchor order, and their classification scores (B, K); `sampling`
        does not apply. The output is the highest-scored mode."""
        poses, logits = self.denoise(features, generator)
        return poses, logits.sigmoid()
