"""Sine embeddings shared by the planners: of a scalar (flow time, diffusion step, a continuous reward) and
of poses (waypoints and headings).

The planners' embeddings differ only in conventions (which of sine and cosine comes first, whether a
heading enters, how the features of a pose are ordered, whether the MLP has a LayerNorm); each caller
passes its own, so every embedding computes what its planner always computed, bit for bit, and its
parameters keep their names (`mlp.0.weight`, ...) and their order of initialisation.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


def sinusoidal_embedding(values: Tensor, dim: int, *, max_period: float, cos_first: bool) -> Tensor:
    """(...) -> (..., dim): sin(v f_i) and cos(v f_i) with f_i = max_period^(-i / (dim / 2)), i < dim / 2,
    geometric frequencies from 1 down to about 1 / max_period (the transformer / DDPM embedding); the dim / 2
    sines first, or the cosines first if `cos_first`."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=values.device) / half)  # (half,)
    angles = values.unsqueeze(-1).float() * freqs  # (..., half)
    sines, cosines = torch.sin(angles), torch.cos(angles)
    return torch.cat([cosines, sines] if cos_first else [sines, cosines], dim=-1)


def octave_frequencies(num_frequencies: int) -> Tensor:
    """pi * 2^k, k < F: over coordinates scaled to [-1, 1] the lowest resolves the whole range, the highest
    1 / 2^(F-1) of it."""
    return math.pi * 2.0 ** torch.arange(num_frequencies)


class PoseEmbedding(nn.Module):
    """Sine features of poses, then an MLP to d_model: Linear, ReLU, (LayerNorm,) Linear.

    A pose's x and y, divided by `coord_scale` (after clamping them to +-coord_scale if `clamp`), enter as the
    sines and cosines of their octaves (`octave_frequencies`); with `heading`, the heading theta (the pose's
    third value) enters as the sines and cosines of its harmonics k theta, k = 1..F, which keep the embedding
    periodic in theta. Features of one pose: [sin x, sin y, cos x, cos y, sin k theta, cos k theta] (each F
    wide), or with `per_coordinate` [sin x, cos x, sin y, cos y].

    num_waypoints None: each pose is embedded alone, (..., C) -> (..., D); W: the W poses of a trajectory are
    embedded together, their features concatenated, (..., W, C) -> (..., D).
    """

    def __init__(
        self,
        num_frequencies: int,
        d_model: int,
        *,
        num_waypoints: int | None,
        coord_scale: float,
        clamp: bool,
        heading: bool,
        per_coordinate: bool,
        layer_norm: bool,
    ):
        super().__init__()
        self.num_waypoints, self.coord_scale, self.clamp = num_waypoints, coord_scale, clamp
        self.heading, self.per_coordinate = heading, per_coordinate
        self.register_buffer("freqs", octave_frequencies(num_frequencies), persistent=False)
        per_pose = (6 if heading else 4) * num_frequencies
        layers = [nn.Linear((num_waypoints or 1) * per_pose, d_model), nn.ReLU()]
        layers += [nn.LayerNorm(d_model)] if layer_norm else []
        self.mlp = nn.Sequential(*layers, nn.Linear(d_model, d_model))

    def pose_features(self, poses: Tensor) -> Tensor:
        """(..., C) poses -> (..., 4F or 6F) sine features."""
        xy = poses[..., :2]
        if self.clamp:
            xy = xy.clamp(-self.coord_scale, self.coord_scale)
        phase = (xy / self.coord_scale)[..., None] * self.freqs  # (..., 2, F)
        if self.per_coordinate:
            features = [torch.cat([phase.sin(), phase.cos()], dim=-1).flatten(-2)]  # (..., 4F)
        else:
            features = [phase.sin().flatten(-2), phase.cos().flatten(-2)]  # (..., 2F) each
        if self.heading:
            harmonics = torch.arange(1, len(self.freqs) + 1, device=poses.device)
            k_theta = poses[..., 2:3] * harmonics  # (..., F)
            features += [k_theta.sin(), k_theta.cos()]
        return torch.cat(features, dim=-1)

    def forward(self, poses: Tensor) -> Tensor:
        features = self.pose_features(poses)  # (..., [W,] 4F or 6F)
        if self.num_waypoints is not None:
            features = features.flatten(-2)  # (..., W * (4F or 6F)): one token per trajectory
        return self.mlp(features)  # (..., D)
