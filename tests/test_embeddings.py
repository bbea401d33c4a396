"""The shared sine embeddings (flowr2a.models.embeddings) compute what each planner's own copy computed, bit
for bit, and every planner's parameters keep their names and shapes, so the checkpoints trained before the
copies were merged still load.

Each `old_*` function below is a planner's embedding as it was written in its model file (the flow decoder,
the reward encoder, DiffusionDrive, the mode selector, iPad); each test runs the planner's embedding as built
from the default configs on the same inputs and compares with torch.equal. tests/state_dict_keys.json holds
the state_dict keys (and shapes) of FlowR2A and each baseline, recorded before the merge.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from conftest import composed

from flowr2a.models.diffusiondrive import TIME_MAX_PERIOD
from flowr2a.models.embeddings import PoseEmbedding, sinusoidal_embedding
from flowr2a.models.flow_decoder import MAX_PERIOD as DECODER_MAX_PERIOD
from flowr2a.models.reward_encoder import MAX_PERIOD as REWARD_MAX_PERIOD
from flowr2a.models.reward_encoder import ContinuousEmbedder
from flowr2a.training.planners import planner_module

STATE_DICT_KEYS = json.loads((Path(__file__).parent / "state_dict_keys.json").read_text())
BASELINES = ("hydra_mdp", "ipad", "diffusiondrive", "transfuser")
MODELS = {"default": (), **{f"model={kind}": (f"model={kind}",) for kind in BASELINES}}


@pytest.fixture(scope="module")
def planners():
    """Each planner's LightningModule from the default configs (whose state_dict a checkpoint holds)."""
    torch.manual_seed(0)
    return {name: planner_module(composed(*overrides)) for name, overrides in MODELS.items()}


@pytest.fixture(scope="module")
def models(planners):
    return {name: planner.model for name, planner in planners.items()}


def poses(generator, *shape):
    """(..., 3) poses: xy in metres, past the selector's +-32 m clamp, and headings over the whole circle."""
    xy = (torch.rand((*shape, 2), generator=generator) * 2 - 1) * 60.0
    heading = (torch.rand((*shape, 1), generator=generator) * 2 - 1) * math.pi
    return torch.cat([xy, heading], dim=-1)


# --- the old embeddings, as their planners wrote them -------------------------------------------------------
def old_flow_decoder_sinusoid(values, dim, max_period=10000.0):
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=values.device) / half)
    angles = values.unsqueeze(-1).float() * freqs
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


def old_reward_sinusoid(x, dim):
    half = dim // 2
    freqs = torch.exp(-math.log(10_000.0) * torch.arange(half, device=x.device) / half)
    args = x.float()[..., None] * freqs
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


def old_diffusiondrive_sinusoid(t, dim):
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / half)
    phase = t.float()[:, None] * freqs
    return torch.cat([phase.sin(), phase.cos()], dim=-1)


def old_selector_trajectory_embedding(mlp, clamp, num_frequencies, trajectories):
    freqs = math.pi * 2.0 ** torch.arange(num_frequencies)
    xy = trajectories[..., :2].clamp(-clamp, clamp) / clamp
    phase = xy[..., None] * freqs
    heading = trajectories[..., 2:3] * torch.arange(1, len(freqs) + 1)
    features = torch.cat(
        [phase.sin().flatten(-2), phase.cos().flatten(-2), heading.sin(), heading.cos()], dim=-1
    )
    return mlp(features.flatten(-2))


def old_diffusiondrive_waypoint_embedding(mlp, num_frequencies, xy):
    freqs = math.pi * 2.0 ** torch.arange(num_frequencies)
    phase = xy[..., None] * freqs
    features = torch.cat([phase.sin(), phase.cos()], dim=-1)
    return mlp(features.flatten(2))


def old_ipad_pose_embedding(mlp, scale, num_frequencies, poses):
    freqs = math.pi * 2.0 ** torch.arange(num_frequencies)
    phase = (poses[..., :2, None] / scale) * freqs
    harmonics = torch.arange(1, len(freqs) + 1)
    heading = poses[..., 2:3] * harmonics
    features = [phase.sin().flatten(-2), phase.cos().flatten(-2), heading.sin(), heading.cos()]
    return mlp(torch.cat(features, dim=-1))


# --- the scalar sinusoids -----------------------------------------------------------------------------------
def test_the_flow_decoder_time_and_pose_sinusoids_are_the_old_ones(models):
    decoder = models["default"].decoder
    cfg = decoder.cfg
    g = torch.Generator().manual_seed(1)
    t = torch.rand(3, 7, generator=g)
    z_t = torch.randn(3, 7, cfg.num_waypoints, cfg.pose_dim, generator=g)
    for values, dim in ((t * cfg.time_scale, cfg.d_time), (z_t * cfg.pose_scale, 2 * cfg.pose_frequencies)):
        shared = sinusoidal_embedding(values, dim, max_period=DECODER_MAX_PERIOD, cos_first=False)
        assert torch.equal(shared, old_flow_decoder_sinusoid(values, dim))
    # The decoder's pose tokens: the sinusoid beside the raw value, its MLP, the learned waypoint embedding.
    sines = old_flow_decoder_sinusoid(z_t * cfg.pose_scale, 2 * cfg.pose_frequencies)
    old = (
        decoder.pose_embed(torch.cat([sines, z_t.unsqueeze(-1)], dim=-1).flatten(-2)) + decoder.waypoint_embed
    )
    assert torch.equal(decoder.embed_poses(z_t), old)


def test_the_continuous_reward_embedding_is_the_old_cosine_first_one(models):
    embedders = [
        e for e in models["default"].reward_encoder.embedders.values() if isinstance(e, ContinuousEmbedder)
    ]
    assert embedders  # the default variant has continuous rewards (pdm_score, ep_safe)
    value = torch.rand(4, 6, generator=torch.Generator().manual_seed(2))
    for embedder in embedders:
        old = embedder.mlp(old_reward_sinusoid(value * embedder.spec.scale, embedder.embed_dim))
        assert torch.equal(embedder(value), old)
        shared = sinusoidal_embedding(value, embedder.embed_dim, max_period=REWARD_MAX_PERIOD, cos_first=True)
        assert torch.equal(shared, old_reward_sinusoid(value, embedder.embed_dim))


def test_the_diffusion_step_embedding_is_the_old_one(models):
    d_time = models["model=diffusiondrive"].cfg.d_time
    t = torch.randint(0, 1000, (9,), generator=torch.Generator().manual_seed(3))
    shared = sinusoidal_embedding(t, d_time, max_period=TIME_MAX_PERIOD, cos_first=False)
    assert torch.equal(shared, old_diffusiondrive_sinusoid(t, d_time))


def test_sine_and_cosine_order_and_the_frequencies():
    """The formula itself: [sin | cos] (or [cos | sin]) of v * max_period^(-i / half)."""
    values = torch.tensor([0.0, 0.5, 3.0])
    out = sinusoidal_embedding(values, 4, max_period=100.0, cos_first=False)  # frequencies 1 and 1/10
    expected = torch.stack([values.sin(), (values / 10).sin(), values.cos(), (values / 10).cos()], dim=-1)
    torch.testing.assert_close(out, expected)
    flipped = sinusoidal_embedding(values, 4, max_period=100.0, cos_first=True)
    assert torch.equal(flipped, torch.cat([out[:, 2:], out[:, :2]], dim=-1))


# --- the pose embeddings ------------------------------------------------------------------------------------
def test_the_selector_trajectory_embedding_is_the_old_one(models):
    embed = models["default"].selector.embed
    cfg = models["default"].selector.config
    trajectories = poses(torch.Generator().manual_seed(4), 2, 5, cfg.num_waypoints)  # (B, P, N, 3)
    old = old_selector_trajectory_embedding(embed.mlp, cfg.coord_clamp, cfg.num_frequencies, trajectories)
    assert torch.equal(embed(trajectories), old)


def test_the_diffusiondrive_waypoint_embedding_is_the_old_one(models):
    model = models["model=diffusiondrive"]
    xy = torch.rand(
        2, model.cfg.num_anchors, model.cfg.num_poses, 2, generator=torch.Generator().manual_seed(5)
    )
    old = old_diffusiondrive_waypoint_embedding(model.query_embed.mlp, model.cfg.pose_frequencies, xy * 2 - 1)
    assert torch.equal(model.query_embed(xy * 2 - 1), old)


def test_the_ipad_pose_embedding_is_the_old_one(models):
    model = models["model=ipad"]
    embed, cfg = model.refiner.pose_embed, model.cfg
    pose_tokens = poses(torch.Generator().manual_seed(6), 2, cfg.num_proposals, cfg.num_poses)  # (B, K, P, 3)
    old = old_ipad_pose_embedding(embed.mlp, cfg.coord_scale, cfg.pose_frequencies, pose_tokens)
    assert torch.equal(embed(pose_tokens), old)


def test_a_pose_embedding_per_pose_and_per_trajectory():
    """Per pose (..., 3) -> (..., D) and per trajectory (..., W, 3) -> (..., D)."""
    per_pose = PoseEmbedding(4, 16, num_waypoints=None, coord_scale=32.0, clamp=False, heading=True,
                             per_coordinate=False, layer_norm=False)  # fmt: skip
    per_trajectory = PoseEmbedding(4, 16, num_waypoints=8, coord_scale=1.0, clamp=False, heading=False,
                                   per_coordinate=True, layer_norm=True)  # fmt: skip
    g = torch.Generator().manual_seed(7)
    assert per_pose(poses(g, 2, 5)).shape == (2, 5, 16)
    assert per_trajectory(torch.rand(2, 5, 8, 2, generator=g)).shape == (2, 5, 16)
    assert [name for name, _ in per_trajectory.state_dict().items()] == [
        "mlp.0.weight",
        "mlp.0.bias",
        "mlp.2.weight",
        "mlp.2.bias",
        "mlp.3.weight",
        "mlp.3.bias",
    ]  # the frequencies are not saved: a checkpoint holds the MLP only


# --- checkpoints --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(MODELS))
def test_state_dict_keys_and_shapes_are_unchanged(planners, name):
    """FlowR2A's and each baseline's parameters, as checkpoints trained before the merge hold them."""
    keys = [f"{k} {tuple(v.shape)}" for k, v in planners[name].state_dict().items()]
    assert keys == STATE_DICT_KEYS[name]
