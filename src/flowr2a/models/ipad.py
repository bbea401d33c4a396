"""iPad, the iterative proposal-centric planner (docs/method.md §6.4, Kguo-cs/iPad's `pad_model.py` and
`traj_refiner.py`): a fixed set of learned proposals refined in a loop, and a scorer trained on online
simulation of the model's own proposals.

  1. K proposals x P poses = K * P learned query tokens; the scene's status token is added to every one
     (iPad's ego-history encoding).
  2. An MLP decodes each proposal's P tokens, concatenated in order, into its P poses (x, y, heading): the
     initial proposals.
  3. `iterations` times, one shared refiner layer, anchored on the current poses (detached):
       a. each token's pose embedding is added to its attention queries and keys (where it sits);
       b. self-attention among all K * P proposal tokens (iPad's "temporal self-attention");
       c. the BEV feature map sampled at the token's pose (our stand-in for iPad's deformable spatial
          cross-attention into camera features at pillar points around the ego box: our perception is a
          BEV raster, so the map is read where the ego would be);
       d. cross-attention to the scene tokens and to the agent tokens, then an FFN;
     and the MLP decodes the refined poses.
  4. Scorer: max-pool over each proposal's P tokens -> MLP -> logits of the sub-scores and of the target
     score (PDMS); a per-token head predicts the ego-area flags (non-drivable, off-route) at each pose.
Inference: the last iteration's K proposals, scored sigma(target logit); the output is the best-scored.

Training (`losses`): winner-takes-all L1 per iteration (the minimum over proposals of the mean L1 to the
human trajectory), accumulated L <- decay * L_prev + L_i, so the last iteration weighs most; BCE of the
target logit against the simulated score of each (detached) final proposal; BCE of the sub-score logits
(weight 0 in the reference); BCE of the ego-area flags (weight 2). Labels come from our scorer run on the
proposals during training (`flowr2a.training.online_labels`), as iPad runs the PDM scorer on Ray workers;
only `online_label_fraction` of each batch's scenes are simulated (a scene's map context costs ~0.4-0.7 s
to build on one core, ~6x the scoring of its 64 proposals; iPad simulates every scene on a GPU cluster).

Not copied: the key-agent prediction head (the corners of the colliding / TTC agents; our scorer does not
name them) and the camera pipeline; diversity weight 0 as in the reference.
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
from flowr2a.data.label_schema import TERNARY
from flowr2a.models.embeddings import PoseEmbedding
from flowr2a.models.perception import POSE_DIMS, PerceptionConfig, PerceptionEncoder, SceneFeatures
from flowr2a.models.planner import BaselinePlanner
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.models.selector import waypoint_grid

# What the scorer can be trained on: the scorer's per-trajectory metrics (flowr2a.sim.result).
SCORE_METRICS = ("nc", "nc_v1", "dac", "ddc", "tlc", "ttc", "ttc_v1", "ep", "ep_v1", "lk", "c", "hc", "pdms",
                 "epdms")  # fmt: skip
EGO_AREA = "ego_area"  # (P, 8, 2) flags [non-drivable, off-route]


@dataclass(frozen=True)
class IPadConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    num_proposals: int = 64  # K
    num_poses: int = 8  # P
    d_model: int = 64
    num_heads: int = 4
    ffn_dim: int = 256
    dropout: float = 0.0
    iterations: int = 4  # refinement passes of the one shared refiner layer
    pose_frequencies: int = 8  # sine frequencies per coordinate of the pose embedding
    coord_scale: float = 32.0  # m: xy / coord_scale before the sine embedding
    score_target: str = "pdms"  # the score the output maximises
    sub_scores: tuple[str, ...] = ("nc_v1", "dac", "ep_v1", "ttc_v1", "c")
    # losses
    trajectory_weight: float = 1.0
    trajectory_decay: float = 0.1  # L <- decay * L_prev + L_i over the iterations
    score_weight: float = 1.0
    sub_score_weight: float = 0.0
    ego_area_weight: float = 2.0
    # share of each batch's scenes whose final proposals are simulated to train the scorer (the first ones
    # of the shuffled batch; the refinement loss uses every scene): online simulation is most of a step
    online_label_fraction: float = 0.25
    # extent of the BEV feature map (derived from features.inputs.grid)
    x_range: tuple[float, float] = (-16.0, 48.0)
    y_range: tuple[float, float] = (-32.0, 32.0)

    def __post_init__(self):
        if min(self.num_proposals, self.iterations, self.num_heads) < 1 or self.d_model % self.num_heads:
            raise ValueError(
                f"model.num_proposals={self.num_proposals}, iterations={self.iterations} must be >= 1 and "
                f"model.d_model={self.d_model} divisible by num_heads={self.num_heads}"
            )
        unknown = sorted({self.score_target, *self.sub_scores} - set(SCORE_METRICS))
        if unknown:
            raise ValueError(f"model.score_target / sub_scores name {unknown}; allowed: {SCORE_METRICS}")
        weights = (self.trajectory_weight, self.score_weight, self.sub_score_weight, self.ego_area_weight)
        if min(weights) < 0 or not 0 <= self.trajectory_decay <= 1 or self.coord_scale <= 0:
            raise ValueError(
                f"model loss weights {weights} must be >= 0, trajectory_decay={self.trajectory_decay} in "
                f"[0, 1], coord_scale={self.coord_scale} > 0"
            )
        if not 0 < self.online_label_fraction <= 1:
            raise ValueError(f"model.online_label_fraction={self.online_label_fraction} must be in (0, 1]")

    def labeled_scenes(self, batch_size: int) -> int:
        """How many of a batch's scenes get online labels: at least one."""
        return max(1, round(self.online_label_fraction * batch_size))

    @property
    def score_names(self) -> tuple[str, ...]:
        """The scorer's logits, in order: the sub-scores, then the target."""
        return (*self.sub_scores, self.score_target)

    @property
    def labels(self) -> tuple[str, ...]:
        """What the online simulation must return for the losses."""
        return (*dict.fromkeys(self.score_names), EGO_AREA)

    @classmethod
    def from_dict(cls, data: dict | None, features: FeatureConfig) -> IPadConfig:
        data = dict(data or {})
        perception = PerceptionConfig.from_model_config(
            data.pop("perception", None), features, "model.perception"
        )
        if "sub_scores" in data:
            data["sub_scores"] = tuple(data["sub_scores"])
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
def winner_takes_all_l1(proposals: Tensor, human: Tensor) -> Tensor:
    """Mean over scenes of min over proposals of the mean L1 to the human: (B, K, P, 3), (B, P, 3) -> ()."""
    distance = (proposals - human[:, None]).abs().flatten(2).mean(-1)  # (B, K)
    return distance.min(dim=-1).values.mean()


def refinement_loss(iterations: list[Tensor], human: Tensor, decay: float) -> Tensor:
    """L <- decay * L_prev + L_i over the iterations' proposals, first to last."""
    loss = human.new_zeros(())
    for proposals in iterations:
        loss = decay * loss + winner_takes_all_l1(proposals, human)
    return loss


def score_losses(logits: dict[str, Tensor], labels: dict[str, Tensor], cfg: IPadConfig) -> dict[str, Tensor]:
    """BCE of every score logit (B, K) against the simulated label, and of the ego-area flags."""
    out = {}
    for name in dict.fromkeys(cfg.score_names):
        target = labels[name].float()
        target = (target == 1.0).float() if name in TERNARY else target  # labels {0, 0.5, 1}: [label == 1]
        out[name] = F.binary_cross_entropy_with_logits(logits[name], target)
    out[EGO_AREA] = F.binary_cross_entropy_with_logits(logits[EGO_AREA], labels[EGO_AREA].float())
    return out


# ============================================================================================== model
class RefinerLayer(nn.Module):
    """One refinement pass over the proposal tokens, anchored on their current poses (module docstring 3)."""

    def __init__(self, cfg: IPadConfig):
        super().__init__()
        d, h, p = cfg.d_model, cfg.num_heads, cfg.dropout
        self.cfg = cfg
        self.pose_embed = PoseEmbedding(  # each pose its own token: xy / coord_scale and the heading
            cfg.pose_frequencies, d, num_waypoints=None, coord_scale=cfg.coord_scale, clamp=False,
            heading=True, per_coordinate=False, layer_norm=False,
        )  # fmt: skip
        self.norm_self, self.self_attention = (
            nn.LayerNorm(d),
            nn.MultiheadAttention(d, h, p, batch_first=True),
        )
        self.norm_bev, self.bev_value = (
            nn.LayerNorm(d),
            nn.Linear(cfg.perception.bev_channels + cfg.perception.d_model, d),
        )
        self.norm_ctx, self.ctx_attention = nn.LayerNorm(d), nn.MultiheadAttention(d, h, p, batch_first=True)
        self.norm_agt, self.agt_attention = nn.LayerNorm(d), nn.MultiheadAttention(d, h, p, batch_first=True)
        self.norm_ffn = nn.LayerNorm(d)
        self.ffn = nn.Sequential(nn.Linear(d, cfg.ffn_dim), nn.GELU(), nn.Linear(cfg.ffn_dim, d))
        self.drop = nn.Dropout(p)

    def forward(self, q: Tensor, poses: Tensor, bev: Tensor, context: Tensor, agents: Tensor) -> Tensor:
        # q (B, K*P, D); poses (B, K, P, 3) detached; bev (B, C, Hf, Wf); context (B, T, D); agents (B, A, D)
        position = self.pose_embed(poses.flatten(1, 2))  # (B, K*P, D), in queries and keys only
        x = self.norm_self(q)
        q = q + self.drop(self.self_attention(x + position, x + position, x, need_weights=False)[0])
        grid = waypoint_grid(poses[..., :2], self.cfg.x_range, self.cfg.y_range)  # (B, K, P, 2)
        samples = F.grid_sample(bev, grid, padding_mode="zeros", align_corners=False)  # (B, C, K, P)
        q = q + self.drop(self.bev_value(samples.flatten(2).transpose(1, 2)))  # (B, K*P, D)
        x = self.norm_ctx(q) + position
        q = q + self.drop(self.ctx_attention(x, context, context, need_weights=False)[0])
        x = self.norm_agt(q) + position
        q = q + self.drop(self.agt_attention(x, agents, agents, need_weights=False)[0])
        return q + self.drop(self.ffn(self.norm_ffn(q)))


def _mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(d_in, d_hidden), nn.ReLU(), nn.LayerNorm(d_hidden), nn.Linear(d_hidden, d_out)
    )


class IPad(BaselinePlanner):
    PLAN_STEP = "refinement"  # every iteration + the scorer

    def __init__(self, cfg: IPadConfig):
        super().__init__()
        self.cfg = cfg
        d, d_ctx = cfg.d_model, cfg.perception.d_model
        self.perception = PerceptionEncoder(cfg.perception)
        self.queries = nn.Parameter(torch.randn(cfg.num_proposals * cfg.num_poses, d) * 0.5)  # (K*P, D)
        self.context_proj = nn.Linear(d_ctx, d) if d_ctx != d else nn.Identity()
        self.agent_proj = nn.Linear(d_ctx, d) if d_ctx != d else nn.Identity()
        self.refiner = RefinerLayer(cfg)  # shared by every iteration
        self.norm = nn.LayerNorm(d)  # before the heads: the residual passes grow the tokens
        self.pose_head = _mlp(cfg.num_poses * d, cfg.ffn_dim, cfg.num_poses * POSE_DIMS)
        self.score_head = _mlp(d, cfg.ffn_dim, len(cfg.score_names))
        self.ego_area_head = _mlp(d, d, 2)

    @classmethod
    def from_config(cls, model: dict, features: FeatureConfig, vocab: dict) -> IPad:
        return cls(IPadConfig.from_dict(model, features))

    def planner_losses(self, features, batch, split, online) -> dict[str, Tensor]:
        """The refinement's winner-takes-all L1 plus its scorer's BCE against online labels of its own
        final proposals on the first scenes of the batch (`labeled_scenes`)."""
        if online is None:
            raise RuntimeError("iPad labels its proposals online: fit with datamodule= (or attach_data)")
        poses, tokens = self.refine(features)  # (B, K, P, 3) per decode, (B, K*P, D)
        n = self.cfg.labeled_scenes(len(tokens))  # the first n scenes of the shuffled batch
        labels = online.label(split, batch["scene_index"][:n], poses[-1][:n], self.cfg.labels)
        # (n, K) each, ego_area (n, K, P, 2)
        logits = self.score(tokens[:n])
        return self.losses(poses, logits, labels, batch["target/human_poses"].float())

    def _decode(self, q: Tensor) -> Tensor:
        """Tokens (B, K*P, D) -> poses (B, K, P, 3): x, y metres, heading tanh * pi. A proposal's P tokens
        are decoded together, in order (decoded one by one, they drift to one shared pose)."""
        K, P = self.cfg.num_proposals, self.cfg.num_poses
        proposals = self.norm(q).unflatten(1, (K, P)).flatten(2)  # (B, K, P*D)
        raw = self.pose_head(proposals).unflatten(-1, (P, POSE_DIMS))  # (B, K, P, 3)
        return torch.cat([raw[..., :2], raw[..., 2:].tanh() * math.pi], dim=-1)

    def refine(self, features: SceneFeatures) -> tuple[list[Tensor], Tensor]:
        """Every decode's proposals (B, K, P, 3), the initial one first, and the last tokens (B, K*P, D)."""
        context = self.context_proj(features.context)  # (B, T, D)
        agents = self.agent_proj(features.agents)  # (B, A, D)
        q = self.queries[None] + context[:, -1:]  # (B, K*P, D): plus the status token
        poses = [self._decode(q)]
        for _ in range(self.cfg.iterations):
            q = self.refiner(q, poses[-1].detach(), features.bev_features, context, agents)
            poses.append(self._decode(q))
        return poses, q

    def score(self, q: Tensor) -> dict[str, Tensor]:
        """The scorer on tokens (B, K*P, D): each score's logits (B, K) and `ego_area` logits (B, K, P, 2)."""
        K, P = self.cfg.num_proposals, self.cfg.num_poses
        tokens = self.norm(q).unflatten(1, (K, P))  # (B, K, P, D)
        logits = self.score_head(tokens.max(dim=2).values)  # (B, K, S)
        out = {name: logits[..., i] for i, name in enumerate(self.cfg.score_names)}
        out[EGO_AREA] = self.ego_area_head(tokens)  # (B, K, P, 2)
        return out

    def losses(
        self, poses: list[Tensor], logits: dict[str, Tensor], labels: dict[str, Tensor], human: Tensor
    ) -> dict[str, Tensor]:
        """The trajectory, score, sub-score and ego-area terms and their weighted `total`: poses (B, K, P, 3)
        per iteration and human (B, P, 3) of every scene; logits and labels of the labeled scenes (n <= B)."""
        cfg = self.cfg
        out = {"trajectory": refinement_loss(poses, human, cfg.trajectory_decay)}
        scores = score_losses(logits, labels, cfg)
        out["score"] = scores[cfg.score_target]
        sub = [scores[name] for name in cfg.sub_scores if name != cfg.score_target]
        out["sub_scores"] = torch.stack(sub).mean() if sub else human.new_zeros(())
        out[EGO_AREA] = scores[EGO_AREA]
        out["total"] = (
            cfg.trajectory_weight * out["trajectory"]
            + cfg.score_weight * out["score"]
            + cfg.sub_score_weight * out["sub_scores"]
            + cfg.ego_area_weight * out[EGO_AREA]
        )
        return out

    @torch.no_grad()
    def propose(
        self, features: SceneFeatures, sampling: SamplingConfig, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """The last iteration's K proposals (B, K, 8, 3) and sigma(target logit) (B, K); `sampling` does
        not apply (the proposals are the model's own, deterministic)."""
        poses, tokens = self.refine(features)
        return poses[-1], self.score(tokens)[self.cfg.score_target].sigmoid()
