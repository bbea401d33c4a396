"""Perception: NAVSIM Transfuser's decoder and heads on a CNN over our BEV raster (docs/method.md §2).

The world has no cameras or LiDAR, so a small CNN over `input/bev_input` stands in for Transfuser's two
ResNet-34 streams and their fusion transformers; everything after the backbone follows Transfuser:

  1. The backbone's coarsest map is pooled to `token_grid` and projected to `d_model`: the BEV tokens.
  2. One status token, Linear(ego_status), is appended; every one of these "keyval" tokens gets a learned
     positional embedding. They are `SceneFeatures.context`.
  3. 1 + A learned queries (the trajectory query, then A agent queries) run through a transformer decoder
     over the keyval tokens.
  4. Heads: the imitation (IL) MLP gives the anchor trajectory from the trajectory query, the agent head a
     box and a validity logit per agent query, and the BEV semantic head classes on an FPN-style
     upscaled BEV map.

Grid convention: flowr2a.data.raster (rows along x, forward = up; columns along y, left = left). Every
feature map here keeps that layout and covers the same metric area as the input grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig, feature_specs
from flowr2a.world.scene import DrivingCommand

BOX_DIMS = 5  # x, y, heading, length, width
POSE_DIMS = 3  # x, y, heading


@dataclass(frozen=True)
class PerceptionConfig:
    in_channels: int = 8  # bev_input channels (history frames + 4 map channels)
    input_shape: tuple[int, int] = (64, 64)  # (H, W) of bev_input
    ego_status_dim: int = 44
    bev_shape: tuple[int, int] = (64, 64)  # (H, W) of target/bev_semantic
    bev_classes: int = 7
    num_agents: int = 30  # A agent queries
    agent_x_range: tuple[float, float] = (-16.0, 48.0)  # m, the agent head's x = tanh mapped onto this
    agent_y_range: tuple[float, float] = (-32.0, 32.0)
    num_poses: int = 8  # of the anchor trajectory (0.5 s apart)
    # backbone: one conv stage per entry; the first keeps the input resolution so that the FPN ends there
    stage_channels: tuple[int, ...] = (16, 32, 64, 64)
    stage_strides: tuple[int, ...] = (1, 2, 2, 2)
    norm_groups: int = 8  # GroupNorm groups: no batch statistics, so batch 1 (selector, replanning) is safe
    bev_channels: int = 32  # of the upscaled BEV (Transfuser: 64)
    token_grid: tuple[int, int] = (8, 8)  # (Hq, Wq) BEV tokens
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    ffn_dim: int = 256
    dropout: float = 0.0
    # the command one-hot is already in ego_status; an embedding of it on the status token is an ablation
    command_embedding: bool = False

    def __post_init__(self):
        where = "perception"
        if len(self.stage_channels) != len(self.stage_strides) or not self.stage_channels:
            raise ValueError(
                f"{where}.stage_channels={list(self.stage_channels)} and stage_strides="
                f"{list(self.stage_strides)} must be non-empty and of equal length"
            )
        for c in (*self.stage_channels, self.bev_channels):
            if c % self.norm_groups:
                raise ValueError(
                    f"{where}: channel count {c} is not divisible by norm_groups={self.norm_groups}"
                )
        if self.d_model % self.num_heads:
            raise ValueError(
                f"{where}.d_model={self.d_model} must be divisible by num_heads={self.num_heads}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"{where}.dropout={self.dropout} is a probability; allowed: [0, 1)")
        for name in ("agent_x_range", "agent_y_range"):
            low, high = getattr(self, name)
            if not low < high:
                raise ValueError(f"{where}.{name}={[low, high]} must have low < high (m)")

    @classmethod
    def from_features(cls, features: FeatureConfig, **overrides) -> PerceptionConfig:
        """Shapes, agent count and agent range taken from the dataset's FeatureConfig; `overrides` for the rest."""
        specs = feature_specs(features)
        channels, height, width = specs["bev_input"][0]
        shapes = dict(
            in_channels=channels,
            input_shape=(height, width),
            ego_status_dim=specs["ego_status"][0][0],
            bev_shape=specs["bev_semantic"][0],
            num_agents=specs["agent_boxes"][0][0],
            num_poses=specs["human_poses"][0][0],
            agent_x_range=features.targets.agent_x_range,
            agent_y_range=features.targets.agent_y_range,
        )
        return cls(**{**shapes, **overrides})

    @classmethod
    def from_model_config(cls, data: dict | None, features: FeatureConfig, where: str) -> PerceptionConfig:
        """Strictly from a `model.perception` node (unknown keys name the allowed ones); the shapes the
        dataset fixes (FEATURE_DERIVED) are then taken from `features`, whatever the node says."""
        given = from_dict(cls, data or {}, where)
        kept = {f.name: getattr(given, f.name) for f in fields(cls) if f.name not in FEATURE_DERIVED}
        return cls.from_features(features, **kept)


# PerceptionConfig fields that come from the dataset's features (shapes, agent count and range).
FEATURE_DERIVED = (
    "in_channels", "input_shape", "ego_status_dim", "bev_shape", "num_agents", "num_poses", "agent_x_range",
    "agent_y_range",
)  # fmt: skip


@dataclass
class SceneFeatures:
    """What the perception gives the planner and the selector. B batch, T = Hq*Wq + 1 keyval tokens."""

    context: Tensor  # (B, T, D) BEV tokens (row-major over token_grid) then the status token
    agents: Tensor  # (B, A, D) agent query outputs
    ego_query: Tensor  # (B, D) trajectory query output
    # (B, D + bev_channels, Hf, Wf), (Hf, Wf) = input_shape / stage_strides[0] (the input grid by default),
    # covering the same metric area as bev_input (default x [-16, 48] m, y [-32, 32] m, raster layout): the
    # BEV tokens upsampled bilinearly, then the upscaled BEV, i.e. the cross-BEV map (docs/method.md §2)
    # before its Linear+ReLU+LN, which the scorer owns
    bev_features: Tensor
    bev_semantic_logits: Tensor  # (B, bev_classes, *bev_shape)
    agent_boxes: Tensor  # (B, A, 5) x, y (tanh onto the agent range), heading (tanh * pi), length, width
    agent_logits: Tensor  # (B, A) validity logits
    anchor: Tensor  # (B, num_poses, 3) x, y unbounded (m), heading tanh * pi


def _conv_block(c_in: int, c_out: int, stride: int, groups: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.GroupNorm(groups, c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.GroupNorm(groups, c_out),
        nn.ReLU(inplace=True),
    )


class BevBackbone(nn.Module):
    """Conv stages over the raster and an FPN-style top-down path back to the first stage's resolution."""

    def __init__(self, cfg: PerceptionConfig):
        super().__init__()
        c_in = (cfg.in_channels, *cfg.stage_channels[:-1])
        self.stages = nn.ModuleList(
            _conv_block(a, b, s, cfg.norm_groups)
            for a, b, s in zip(c_in, cfg.stage_channels, cfg.stage_strides)
        )
        self.laterals = nn.ModuleList(nn.Conv2d(c, cfg.bev_channels, 1) for c in cfg.stage_channels)
        self.smooth = nn.ModuleList(
            nn.Sequential(
                nn.Conv2d(cfg.bev_channels, cfg.bev_channels, 3, padding=1),
                nn.ReLU(inplace=True),
            )
            for _ in cfg.stage_channels[:-1]
        )

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(B, C_in, H, W) -> coarsest map (B, C_last, h, w), upscaled BEV (B, bev_channels, H1, W1)."""
        maps = []
        for stage in self.stages:
            x = stage(x)
            maps.append(x)
        bev = self.laterals[-1](maps[-1])
        for i in range(len(maps) - 2, -1, -1):  # coarse to fine, as Transfuser's top-down path
            bev = F.interpolate(bev, size=maps[i].shape[-2:], mode="bilinear", align_corners=False)
            bev = self.smooth[i](bev + self.laterals[i](maps[i]))
        return maps[-1], bev


def _mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.ReLU(inplace=True), nn.Linear(d_hidden, d_out))


class PerceptionEncoder(nn.Module):
    def __init__(self, cfg: PerceptionConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.backbone = BevBackbone(cfg)
        self.bev_tokens = nn.Conv2d(cfg.stage_channels[-1], d, 1)
        self.status = nn.Linear(cfg.ego_status_dim, d)
        self.command = nn.Embedding(len(DrivingCommand), d) if cfg.command_embedding else None
        num_keyval = cfg.token_grid[0] * cfg.token_grid[1] + 1
        self.keyval_pos = nn.Parameter(torch.randn(1, num_keyval, d) * 0.02)
        self.queries = nn.Parameter(torch.randn(1, 1 + cfg.num_agents, d) * 0.02)  # trajectory, then agents
        layer = nn.TransformerDecoderLayer(
            d, cfg.num_heads, cfg.ffn_dim, cfg.dropout, batch_first=True
        )  # post-norm, as Transfuser
        self.decoder = nn.TransformerDecoder(layer, cfg.num_layers)
        self.trajectory_head = _mlp(d, cfg.ffn_dim, cfg.num_poses * POSE_DIMS)
        self.agent_head = _mlp(d, cfg.ffn_dim, BOX_DIMS)
        self.agent_logit = nn.Linear(d, 1)
        self.bev_head = nn.Sequential(
            nn.Conv2d(cfg.bev_channels, cfg.bev_channels, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(cfg.bev_channels, cfg.bev_classes, 1),
        )
        # the agent head's tanh maps onto the target range, so no box centre outside it is ever predicted
        x_range, y_range = torch.tensor(cfg.agent_x_range), torch.tensor(cfg.agent_y_range)
        self.register_buffer("agent_xy_mid", torch.stack([x_range.mean(), y_range.mean()]), persistent=False)
        self.register_buffer(
            "agent_xy_half", torch.stack([x_range.diff()[0], y_range.diff()[0]]) / 2, persistent=False
        )
        # oneDNN's convolutions are native in channels-last (NHWC): ~20 % faster training steps on a CPU.
        for conv_part in (self.backbone, self.bev_tokens, self.bev_head):
            conv_part.to(memory_format=torch.channels_last)

    def forward(self, bev_input: Tensor, ego_status: Tensor, command: Tensor) -> SceneFeatures:
        cfg = self.cfg
        B = bev_input.shape[0]
        x = bev_input.float().contiguous(memory_format=torch.channels_last)  # (B, C_in, H, W) 0/1 channels
        coarse, upscaled = self.backbone(x)  # (B, C_last, h, w), (B, bev_channels, H, W)

        # 1-2. keyval tokens: pooled BEV tokens and the status token, with learned positions
        bev_tok = self.bev_tokens(F.adaptive_avg_pool2d(coarse, cfg.token_grid))  # (B, D, Hq, Wq)
        status = self.status(ego_status.float())  # (B, D)
        if self.command is not None:
            status = status + self.command(command.long())
        keyval = torch.cat([bev_tok.flatten(2).transpose(1, 2), status[:, None]], dim=1)  # (B, T, D)
        keyval = keyval + self.keyval_pos

        # 3. learned queries through the decoder
        queries = self.decoder(self.queries.expand(B, -1, -1), keyval)  # (B, 1 + A, D)
        ego_query, agents = queries[:, 0], queries[:, 1:]  # (B, D), (B, A, D)

        # 4. heads
        anchor = self.trajectory_head(ego_query).view(B, cfg.num_poses, POSE_DIMS)  # (B, P, 3)
        anchor = torch.cat([anchor[..., :2], anchor[..., 2:].tanh() * math.pi], dim=-1)
        raw_box = self.agent_head(agents)  # (B, A, 5)
        agent_boxes = torch.cat(
            [
                self.agent_xy_mid + self.agent_xy_half * raw_box[..., :2].tanh(),
                raw_box[..., 2:3].tanh() * math.pi,
                raw_box[..., 3:],  # length, width unbounded, as Transfuser
            ],
            dim=-1,
        )
        agent_logits = self.agent_logit(agents).squeeze(-1)  # (B, A)
        bev_logits = self.bev_head(upscaled)  # (B, K, H, W)
        if bev_logits.shape[-2:] != tuple(cfg.bev_shape):
            bev_logits = F.interpolate(bev_logits, size=cfg.bev_shape, mode="bilinear", align_corners=False)

        # cross-BEV map for the selector: token map (with its positions) beside the upscaled BEV
        token_map = keyval[:, :-1].transpose(1, 2).reshape(B, -1, *cfg.token_grid)  # (B, D, Hq, Wq)
        token_map = F.interpolate(token_map, size=upscaled.shape[-2:], mode="bilinear", align_corners=False)
        bev_features = torch.cat([token_map, upscaled], dim=1)  # (B, D + bev_channels, H, W)

        return SceneFeatures(
            context=keyval,
            agents=agents,
            ego_query=ego_query,
            bev_features=bev_features,
            bev_semantic_logits=bev_logits,
            agent_boxes=agent_boxes,
            agent_logits=agent_logits,
            anchor=anchor,
        )
