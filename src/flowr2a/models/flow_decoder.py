"""The flow-based action decoder (paper Sec. "Flow-based Action Decoder", App. "Flow-based Action Decoder").

x-prediction: given the noisy trajectory z_t, the time t and the condition (scene tokens plus the reward
embedding r_c), predict the clean trajectory x. One token per waypoint. Each block, all pre-norm residual:

1. AdaLN -> self-attention over the proposal's 8 waypoint tokens;
2. AdaLN -> cross-attention to the scene's context tokens;
3. AdaLN -> cross-attention to the agent tokens, with dropout on its output;
4. AdaLN -> GEGLU FFN.

AdaLN is AdaLN-Zero-style (DiT): from concat(time embedding, r_c) each block predicts a (shift, scale, gate)
per sub-layer; the modulation layers start at zero, so every block starts as the identity. (The FlowR2A
code uses plain scale/shift AdaLN without gates or zero init.)

N proposals of a scene share its context: the decoder takes z_t (B, N, 8, 4) and scene tokens (B, T, D_ctx)
and never repeats the scene tokens per proposal. Cross-attention treats queries independently, so the
N * 8 tokens of a scene are one query sequence over that scene's keys and values, which are projected once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowr2a.flow.euler_solver import DecoderFn
from flowr2a.models.embeddings import sinusoidal_embedding

MAX_PERIOD = 10_000.0  # longest period of the pose and time sinusoids


@dataclass
class FlowDecoderConfig:
    d_model: int = 64
    num_blocks: int = 2
    num_heads: int = 4
    ffn_mult: int = 4  # FFN hidden = ffn_mult * d_model
    agent_dropout: float = 0.1  # on the agent cross-attention output, against overfitting to agents
    d_time: int = 64  # time-embedding dim (sinusoid and MLP output)
    d_cond: int = 64  # C of the reward condition r_c
    d_context: int = 64  # D_ctx of the context and agent tokens; projected to d_model
    num_waypoints: int = 8
    pose_dim: int = 4  # (x_n, y_n, sin h, cos h)
    pose_frequencies: int = 16  # sine-embedding frequencies per pose dim
    pose_scale: float = 2 * math.pi  # pose values are multiplied by this before the sinusoid (DAB-DETR)
    time_scale: float = 1000.0  # t in [0, 1] is multiplied by this before the sinusoid

    def __post_init__(self):
        if self.d_model % self.num_heads:
            raise ValueError(f"d_model={self.d_model} must be divisible by num_heads={self.num_heads}")
        if self.d_time % 2:
            raise ValueError(f"d_time={self.d_time} must be even")
        if not 0.0 <= self.agent_dropout < 1.0:
            raise ValueError(f"agent_dropout={self.agent_dropout} must be in [0, 1)")


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """AdaLN: normalised x, scaled and shifted per proposal. x (B, N, W, D); shift, scale (B, N, 1, D)."""
    return torch.addcmul(shift, x, 1 + scale)  # x (1 + scale) + shift in one pass over x


class Attention(nn.Module):
    """Multi-head attention of queries (B, L, D) over a source (B, S, D)."""

    def __init__(self, d_model: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.query = nn.Linear(d_model, d_model)
        self.key_value = nn.Linear(d_model, 2 * d_model)
        self.proj = nn.Linear(d_model, d_model)

    def forward(self, x: Tensor, source: Tensor) -> Tensor:
        B, L, D = x.shape
        S, H = source.shape[1], self.num_heads
        q = self.query(x).view(B, L, H, D // H).transpose(1, 2)  # (B, H, L, Dh)
        k, v = self.key_value(source).view(B, S, 2, H, D // H).permute(2, 0, 3, 1, 4)  # each (B, H, S, Dh)
        y = F.scaled_dot_product_attention(q, k, v)  # (B, H, L, Dh)
        return self.proj(y.transpose(1, 2).reshape(B, L, D))


class GEGLU(nn.Module):
    def __init__(self, d_model: int, d_hidden: int):
        super().__init__()
        self.up = nn.Linear(d_model, 2 * d_hidden)
        self.down = nn.Linear(d_hidden, d_model)

    def forward(self, x: Tensor) -> Tensor:
        value, gate = self.up(x).chunk(2, dim=-1)
        return self.down(value * F.gelu(gate))


class DecoderBlock(nn.Module):
    NUM_SUBLAYERS = 4  # self-attention, context attention, agent attention, FFN

    def __init__(self, cfg: FlowDecoderConfig):
        super().__init__()
        d = cfg.d_model
        # Affine-free norms: AdaLN supplies the per-proposal scale and shift.
        self.norms = nn.ModuleList(
            nn.LayerNorm(d, elementwise_affine=False) for _ in range(self.NUM_SUBLAYERS)
        )
        self.self_attn = Attention(d, cfg.num_heads)
        self.context_attn = Attention(d, cfg.num_heads)
        self.agent_attn = Attention(d, cfg.num_heads)
        self.agent_dropout = nn.Dropout(cfg.agent_dropout)
        self.ffn = GEGLU(d, cfg.ffn_mult * d)
        self.modulation = nn.Sequential(
            nn.SiLU(), nn.Linear(cfg.d_time + cfg.d_cond, 3 * self.NUM_SUBLAYERS * d)
        )
        # AdaLN-Zero: zero gates make the block the identity at init, which keeps deep stacks stable early.
        nn.init.zeros_(self.modulation[1].weight)
        nn.init.zeros_(self.modulation[1].bias)

    def forward(self, x: Tensor, signal: Tensor, context: Tensor, agents: Tensor) -> Tensor:
        """x (B, N, W, D); signal (B, N, d_time + d_cond); context (B, T, D); agents (B, A, D)."""
        B, N, W, D = x.shape
        mods = self.modulation(signal).unsqueeze(2).chunk(3 * self.NUM_SUBLAYERS, dim=-1)  # each (B, N, 1, D)
        shift, scale, gate = mods[0::3], mods[1::3], mods[2::3]

        # 1. Self-attention: a proposal's waypoints see each other, never another proposal's.
        h = modulate(self.norms[0](x), shift[0], scale[0]).view(B * N, W, D)
        x = torch.addcmul(x, gate[0], self.self_attn(h, h).view(B, N, W, D))  # x + gate * sublayer
        # 2. Context cross-attention: all N * W tokens of a scene query the scene's tokens at once.
        h = modulate(self.norms[1](x), shift[1], scale[1]).view(B, N * W, D)
        x = torch.addcmul(x, gate[1], self.context_attn(h, context).view(B, N, W, D))
        # 3. Agent cross-attention, with dropout on its output.
        h = modulate(self.norms[2](x), shift[2], scale[2]).view(B, N * W, D)
        x = torch.addcmul(x, gate[2], self.agent_dropout(self.agent_attn(h, agents)).view(B, N, W, D))
        # 4. FFN.
        h = modulate(self.norms[3](x), shift[3], scale[3])
        return torch.addcmul(x, gate[3], self.ffn(h))


class FlowDecoder(nn.Module):
    def __init__(self, cfg: FlowDecoderConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        pose_features = cfg.pose_dim * (2 * cfg.pose_frequencies + 1)  # sinusoid plus the raw value
        self.pose_embed = nn.Sequential(nn.Linear(pose_features, d), nn.SiLU(), nn.Linear(d, d))
        self.waypoint_embed = nn.Parameter(torch.zeros(cfg.num_waypoints, d))  # learned, per waypoint
        nn.init.normal_(self.waypoint_embed, std=0.02)
        self.time_mlp = nn.Sequential(
            nn.Linear(cfg.d_time, cfg.d_time), nn.SiLU(), nn.Linear(cfg.d_time, cfg.d_time)
        )
        self.context_proj = nn.Linear(cfg.d_context, d)
        self.agent_proj = nn.Linear(cfg.d_context, d)
        self.blocks = nn.ModuleList(DecoderBlock(cfg) for _ in range(cfg.num_blocks))
        self.norm_out = nn.LayerNorm(d, elementwise_affine=False)
        self.modulation_out = nn.Sequential(nn.SiLU(), nn.Linear(cfg.d_time + cfg.d_cond, 2 * d))
        self.head = nn.Linear(d, cfg.pose_dim)
        for layer in (self.modulation_out[1], self.head):  # DiT: the output starts at x_pred = 0
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def embed_poses(self, z_t: Tensor) -> Tensor:
        """(B, N, W, 4) -> (B, N, W, D): per-dim sinusoid and raw value, an MLP, the waypoint embedding."""
        cfg = self.cfg
        sines = sinusoidal_embedding(
            z_t * cfg.pose_scale, 2 * cfg.pose_frequencies, max_period=MAX_PERIOD, cos_first=False
        )  # (B, N, W, 4, 2F)
        features = torch.cat([sines, z_t.unsqueeze(-1)], dim=-1).flatten(-2)  # (B, N, W, 4 (2F + 1))
        return self.pose_embed(features) + self.waypoint_embed  # (B, N, W, D)

    def forward(self, z_t: Tensor, t: Tensor, cond: Tensor, context: Tensor, agents: Tensor) -> Tensor:
        """z_t (B, N, 8, 4), t (B, N), cond (B, N, C), context (B, T, D_ctx), agents (B, A, D_ctx)
        -> x_pred (B, N, 8, 4)."""
        # 1. Tokens: one per waypoint.
        x = self.embed_poses(z_t)  # (B, N, W, D)
        # 2. Modulation signal: concat(time embedding, reward condition), one per proposal.
        time_emb = self.time_mlp(
            sinusoidal_embedding(
                t * self.cfg.time_scale, self.cfg.d_time, max_period=MAX_PERIOD, cos_first=False
            )
        )  # (B, N, d_time)
        signal = torch.cat([time_emb, cond], dim=-1)  # (B, N, d_time + C)
        # 3. Scene tokens in the model width, once per scene.
        context = self.context_proj(context)  # (B, T, D)
        agents = self.agent_proj(agents)  # (B, A, D)
        for block in self.blocks:
            x = block(x, signal, context, agents)  # (B, N, W, D)
        # 4. Final AdaLN and the linear head give the predicted clean trajectory.
        shift, scale = self.modulation_out(signal).unsqueeze(2).chunk(2, dim=-1)  # each (B, N, 1, D)
        return self.head(modulate(self.norm_out(x), shift, scale))  # (B, N, W, 4)


def guided_decoder_fn(
    decoder: Callable[..., Tensor], cond_high: Tensor, cond_null: Tensor, context: Tensor, agents: Tensor
) -> DecoderFn:
    """A FlowDecoder as the Euler solver's decoder_fn, its conditions and scene tokens bound: cond_high,
    cond_null (B, N, C) per proposal index; scene (B, T | A, D).

    The solver's doubled proposal axis [conditional slots, null slots] gets [r_high, null] conditions and
    shares the scene tokens like any other proposals.
    """

    def decoder_fn(z: Tensor, t: Tensor, proposals: Tensor, with_null: bool) -> Tensor:
        index = proposals[..., None].expand(-1, -1, cond_high.shape[-1])  # (B, M, C)
        cond = torch.gather(cond_high, 1, index)
        if with_null:
            cond = torch.cat([cond, torch.gather(cond_null, 1, index)], dim=1)  # (B, 2M, C)
        return decoder(z, t, cond, context, agents)

    return decoder_fn
