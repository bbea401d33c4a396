"""The mode selector (paper App. "Mode Selector"): scores trajectory proposals and picks the best one.

A lightweight two-layer transformer over one query per proposal. Each layer, all pre-norm:

1. grid-sample BEV attention: bilinearly sample the BEV feature map at the proposal's 8 waypoints and mix
   the samples with softmax weights predicted from the query;
2. cross-attention to the scene (context) tokens;
3. cross-attention to the agent tokens;
4. FFN.

Shallow heads then predict the NAVSIM subscores NC, DAC, TTC, EP, HC (logits), plus, in stage 2, the
per-timestep `ttc_time` (regressed, in units of the 1.5 s cap) and `ego_area` (logits) arrays. The ranking
score follows the paper's Eq. (agg): prod_{NC, DAC} s_k * sum_{EP, TTC, HC} w_k s_k.

Inputs (the perception encoder's contract): `context` (B, T, D_ctx), `agents` (B, A, D_ctx) and
`bev_features` (B, C, Hf, Wf) covering x in [x_min, x_max], y in [y_min, y_max] metres in the ego frame,
row 0 at x_max (front), column 0 at y_max (left); the pixel convention of `flowr2a.data.raster`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowr2a.models.embeddings import PoseEmbedding

SUBSCORE_HEADS = ("nc", "dac", "ttc", "ep", "hc")
MULTIPLICATIVE = ("nc", "dac")  # the paper's M: gates of the final score
WEIGHTED = ("ep", "ttc", "hc")  # the paper's W: summed with weights w_k


@dataclass
class SelectorConfig:
    d_model: int = 64
    d_context: int = 64  # D_ctx of the context and agent tokens
    d_bev: int = 32  # C of the BEV feature map
    layers: int = 2
    heads: int = 4
    ffn_mult: int = 4
    dropout: float = 0.0
    num_waypoints: int = 8
    x_range: tuple[float, float] = (-16.0, 48.0)  # m, extent of bev_features along x (rows, front first)
    y_range: tuple[float, float] = (-32.0, 32.0)  # m, extent along y (columns, left first)
    coord_clamp: float = 32.0  # m; waypoint coordinates are clamped to +-this before the embedding
    num_frequencies: int = 8  # sine-embedding frequencies per coordinate
    head_hidden_blocks: int = 2  # Linear + ReLU + LN blocks before each head's output layer
    stage2_heads: bool = True  # add the ttc_time and ego_area heads (stage 2)
    ttc_time_steps: int = 40

    def __post_init__(self):
        if self.d_model % self.heads:
            raise ValueError(f"d_model={self.d_model} must be divisible by heads={self.heads}")
        for name, (lo, hi) in (("x_range", self.x_range), ("y_range", self.y_range)):
            if not lo < hi:
                raise ValueError(f"{name}={(lo, hi)} must be (min, max) with min < max")


def check_weights(weights: dict[str, float]) -> None:
    unknown = set(weights) - set(WEIGHTED)
    if unknown:
        raise ValueError(f"score weights {sorted(unknown)} are not weighted metrics; allowed: {WEIGHTED}")
    bad = {
        k: w
        for k, w in weights.items()
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not w >= 0
    }
    if bad or not any(w > 0 for w in weights.values()):
        raise ValueError(
            f"score weights {bad or weights}: each must be a number >= 0 and at least one > 0 (they weight the "
            "log-scores of the selector's aggregation)"
        )


def waypoint_grid(xy: Tensor, x_range: tuple[float, float], y_range: tuple[float, float]) -> Tensor:
    """Ego-frame (..., 2) metres -> grid_sample's (..., 2) = (u, v) in [-1, 1] with align_corners=False.

    u indexes columns, which run from y_max (left, u = -1) to y_min; v indexes rows, which run from x_max
    (front, v = -1) to x_min. With align_corners=False, +-1 are the outer edges of the border pixels, so the
    extent is the full covered area and pixel centres sit at x_max - (r + 0.5) * res, as in the raster.
    """
    (x_min, x_max), (y_min, y_max) = x_range, y_range
    u = 2.0 * (y_max - xy[..., 1]) / (y_max - y_min) - 1.0
    v = 2.0 * (x_max - xy[..., 0]) / (x_max - x_min) - 1.0
    return torch.stack([u, v], dim=-1)


def sample_bev(bev_features: Tensor, xy: Tensor, config: SelectorConfig) -> Tensor:
    """Bilinear BEV features at waypoints: (B, C, Hf, Wf), (B, P, N, 2) -> (B, P, N, C).

    Points outside the map read zeros (padding_mode="zeros"), so a far-off waypoint carries no evidence.
    """
    grid = waypoint_grid(xy, config.x_range, config.y_range).to(bev_features.dtype)  # (B, P, N, 2)
    sampled = F.grid_sample(bev_features, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    return sampled.permute(0, 2, 3, 1)  # (B, C, P, N) -> (B, P, N, C)


class BevWaypointAttention(nn.Module):
    """Mix the BEV samples at a proposal's waypoints with softmax weights predicted from its query."""

    def __init__(self, config: SelectorConfig):
        super().__init__()
        self.value = nn.Linear(config.d_bev, config.d_model)
        self.weights = nn.Linear(config.d_model, config.num_waypoints)
        self.out = nn.Linear(config.d_model, config.d_model)

    def forward(self, query: Tensor, samples: Tensor) -> Tensor:
        # query (B, P, D) normalised; samples (B, P, N, C)
        weights = self.weights(query).softmax(dim=-1)  # (B, P, N)
        mixed = (weights[..., None] * self.value(samples)).sum(dim=-2)  # (B, P, D)
        return self.out(mixed)


class SelectorLayer(nn.Module):
    def __init__(self, config: SelectorConfig):
        super().__init__()
        d, h, p = config.d_model, config.heads, config.dropout
        self.norm_bev, self.bev = nn.LayerNorm(d), BevWaypointAttention(config)
        self.norm_ctx, self.ctx = nn.LayerNorm(d), nn.MultiheadAttention(d, h, dropout=p, batch_first=True)
        self.norm_agt, self.agt = nn.LayerNorm(d), nn.MultiheadAttention(d, h, dropout=p, batch_first=True)
        self.norm_ffn = nn.LayerNorm(d)
        self.ffn = nn.Sequential(
            nn.Linear(d, config.ffn_mult * d), nn.GELU(), nn.Dropout(p), nn.Linear(config.ffn_mult * d, d)
        )
        self.drop = nn.Dropout(p)

    def forward(self, q: Tensor, samples: Tensor, context: Tensor, agents: Tensor) -> Tensor:
        # q (B, P, D); samples (B, P, N, C); context (B, T, D); agents (B, A, D)
        # Plain pre-norm residuals; the reference's BEV block returns LN(q) + attn, a quirk not copied.
        q = q + self.drop(self.bev(self.norm_bev(q), samples))
        x = self.norm_ctx(q)
        q = q + self.drop(self.ctx(x, context, context, need_weights=False)[0])
        x = self.norm_agt(q)
        q = q + self.drop(self.agt(x, agents, agents, need_weights=False)[0])
        return q + self.drop(self.ffn(self.norm_ffn(q)))


def _head(config: SelectorConfig, out_features: int) -> nn.Sequential:
    d = config.d_model
    blocks = [
        m for _ in range(config.head_hidden_blocks) for m in (nn.Linear(d, d), nn.ReLU(), nn.LayerNorm(d))
    ]
    return nn.Sequential(*blocks, nn.Linear(d, out_features))


class ModeSelector(nn.Module):
    def __init__(self, config: SelectorConfig):
        super().__init__()
        self.config = config
        # A proposal's waypoints, clamped to +-coord_clamp and scaled to [-1, 1], embedded as one token: the
        # highest octave resolves about coord_clamp / 2^(F-1) metres.
        self.embed = PoseEmbedding(
            config.num_frequencies, config.d_model, num_waypoints=config.num_waypoints,
            coord_scale=config.coord_clamp, clamp=True, heading=True, per_coordinate=False, layer_norm=True,
        )  # fmt: skip
        self.context_proj = nn.Linear(config.d_context, config.d_model)
        self.agent_proj = nn.Linear(config.d_context, config.d_model)
        self.layers = nn.ModuleList(SelectorLayer(config) for _ in range(config.layers))
        self.norm = nn.LayerNorm(config.d_model)
        out = {name: 1 for name in SUBSCORE_HEADS}
        if config.stage2_heads:
            out |= {"ttc_time": config.ttc_time_steps, "ego_area": 2 * config.num_waypoints}
        self.heads = nn.ModuleDict({name: _head(config, n) for name, n in out.items()})

    def forward(
        self, trajectories: Tensor, context: Tensor, agents: Tensor, bev_features: Tensor
    ) -> dict[str, Tensor]:
        """Per-head outputs for (B, P, N, 3) proposals.

        Returns logits `nc`, `dac`, `ttc`, `ep`, `hc` (B, P); with stage-2 heads also `ttc_time` (B, P, 40),
        the predicted ttc_time divided by its 1.5 s cap (an unbounded regression), and `ego_area` logits
        (B, P, N, 2) for [non-drivable, off-route].
        """
        if trajectories.shape[-2:] != (self.config.num_waypoints, 3):
            raise ValueError(
                f"trajectories have shape {tuple(trajectories.shape)}; expected (B, P, {self.config.num_waypoints}, 3)"
            )
        # Waypoints and the map are fixed across layers, so the samples are read once.
        samples = sample_bev(bev_features, trajectories[..., :2], self.config)  # (B, P, N, C)
        context = self.context_proj(context)  # (B, T, D)
        agents = self.agent_proj(agents)  # (B, A, D)
        q = self.embed(trajectories)  # (B, P, D)
        for layer in self.layers:
            q = layer(q, samples, context, agents)
        q = self.norm(q)
        out = {name: head(q) for name, head in self.heads.items()}
        for name in SUBSCORE_HEADS:
            out[name] = out[name].squeeze(-1)  # (B, P)
        if "ego_area" in out:
            out["ego_area"] = out["ego_area"].unflatten(-1, (self.config.num_waypoints, 2))  # (B, P, N, 2)
        return out


def final_score(predictions: dict[str, Tensor], weights: dict[str, float]) -> Tensor:
    """The paper's Eq. (agg): sigma(NC) * sigma(DAC) * sum_{k in EP, TTC, HC} w_k sigma(s_k) -> (B, P).

    The paper sums; the reference code divides by sum_k w_k, which leaves the ranking unchanged. A metric
    missing from `weights` gets weight 0.
    """
    check_weights(weights)
    gate = predictions["nc"].sigmoid() * predictions["dac"].sigmoid()  # (B, P)
    weighted = sum(w * predictions[k].sigmoid() for k, w in weights.items())
    return gate * weighted


def select(final_score: Tensor) -> Tensor:
    """(B, P) scores -> (B,) index of the chosen proposal."""
    return final_score.argmax(dim=-1)
