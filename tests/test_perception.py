"""Perception encoder shapes, Hungarian matching, loss zeros, gradient flow and a tiny overfit."""

import math

import pytest
import torch

from flowr2a.data.features import FeatureConfig, feature_specs
from flowr2a.data.raster import BevGrid
from flowr2a.data.sensor_input import InputConfig
from flowr2a.data.targets import TargetConfig
from flowr2a.models.perception import PerceptionConfig, PerceptionEncoder, SceneFeatures
from flowr2a.models.perception_losses import PerceptionLossWeights, match_agents, perception_losses


@pytest.fixture(autouse=True)
def one_thread():
    # one thread per test: on a busy two-core machine two threads spin against each other, several times slower
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def random_batch(features: FeatureConfig, batch_size: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """A batch with the dataset's names, shapes and dtypes (the command as the loader gives it, int64)."""
    g = torch.Generator().manual_seed(seed)
    specs = feature_specs(features)
    B = batch_size
    num_agents = specs["agent_boxes"][0][0]
    boxes = torch.rand(B, num_agents, 5, generator=g)
    for dim, (low, high) in enumerate((features.targets.agent_x_range, features.targets.agent_y_range)):
        boxes[..., dim] = low + 0.5 + boxes[..., dim] * (high - low - 1.0)  # inside the agent range
    boxes[..., 2] = (boxes[..., 2] * 2 - 1) * 3.0
    boxes[..., 3:] = boxes[..., 3:] * 3 + 1.5
    valid = torch.zeros(B, num_agents, dtype=torch.bool)
    valid[:, : min(5, num_agents - 1)] = True  # nearest first, zero-padded, as the targets
    boxes[~valid] = 0.0
    return {
        "input/bev_input": torch.randint(0, 2, (B, *specs["bev_input"][0]), generator=g, dtype=torch.uint8),
        "input/ego_status": torch.randn(B, *specs["ego_status"][0], generator=g),
        "input/command": torch.randint(0, 4, (B,), generator=g),
        "target/bev_semantic": torch.randint(0, 7, (B, *specs["bev_semantic"][0]), generator=g).to(
            torch.uint8
        ),
        "target/agent_boxes": boxes,
        "target/agent_valid": valid,
        "target/human_poses": torch.randn(B, *specs["human_poses"][0], generator=g),
    }


def run(model: PerceptionEncoder, batch: dict[str, torch.Tensor]) -> SceneFeatures:
    return model(batch["input/bev_input"], batch["input/ego_status"], batch["input/command"])


def tiny_config(features: FeatureConfig, **overrides) -> PerceptionConfig:
    return PerceptionConfig.from_features(
        features, stage_channels=(8, 16, 16, 32), bev_channels=16, d_model=32, ffn_dim=64, **overrides
    )


def check_shapes(out: SceneFeatures, cfg: PerceptionConfig, B: int) -> None:
    H, W = cfg.input_shape
    T = cfg.token_grid[0] * cfg.token_grid[1] + 1
    assert out.context.shape == (B, T, cfg.d_model)
    assert out.agents.shape == (B, cfg.num_agents, cfg.d_model)
    assert out.ego_query.shape == (B, cfg.d_model)
    assert out.bev_features.shape == (B, cfg.d_model + cfg.bev_channels, H, W)
    assert out.bev_semantic_logits.shape == (B, cfg.bev_classes, *cfg.bev_shape)
    assert out.agent_boxes.shape == (B, cfg.num_agents, 5)
    assert out.agent_logits.shape == (B, cfg.num_agents)
    assert out.anchor.shape == (B, cfg.num_poses, 3)
    assert out.anchor[..., 2].abs().max() <= math.pi
    assert out.agent_boxes[..., 2].abs().max() <= math.pi
    x, y = out.agent_boxes[..., 0], out.agent_boxes[..., 1]
    assert cfg.agent_x_range[0] <= x.min() and x.max() <= cfg.agent_x_range[1]
    assert cfg.agent_y_range[0] <= y.min() and y.max() <= cfg.agent_y_range[1]


def test_default_shapes():
    features = FeatureConfig()
    cfg = PerceptionConfig.from_features(features)
    assert cfg == PerceptionConfig()  # the defaults match the dataset's default features
    out = run(PerceptionEncoder(cfg).eval(), random_batch(features, 2))
    check_shapes(out, cfg, 2)


def test_non_default_grid_shapes():
    # a 96 x 48 input (2 history frames) and a finer 192 x 96 semantic target, 12 agents
    grid = BevGrid(x_range=(-24.0, 72.0), y_range=(-24.0, 24.0), resolution=1.0)
    features = FeatureConfig(
        inputs=InputConfig(grid=grid, history_frames=(10, 15)),
        targets=TargetConfig(grid=BevGrid(grid.x_range, grid.y_range, 0.5), max_agents=12),
    )
    cfg = tiny_config(features, token_grid=(6, 4))
    assert (cfg.in_channels, cfg.input_shape, cfg.bev_shape, cfg.ego_status_dim) == (
        6,
        (96, 48),
        (192, 96),
        22,
    )
    out = run(PerceptionEncoder(cfg).eval(), random_batch(features, 3))
    check_shapes(out, cfg, 3)


def test_command_embedding_changes_status_token():
    features = FeatureConfig()
    model = PerceptionEncoder(tiny_config(features, command_embedding=True)).eval()
    batch = random_batch(features, 1)
    a = run(model, batch).context[:, -1]
    batch["input/command"] = (batch["input/command"] + 1) % 4
    assert not torch.allclose(a, run(model, batch).context[:, -1])


def hand_made_features(boxes: torch.Tensor, logits: torch.Tensor, anchor: torch.Tensor) -> SceneFeatures:
    B = boxes.shape[0]
    empty = torch.zeros(B, 0)
    return SceneFeatures(
        context=empty,
        agents=empty,
        ego_query=empty,
        bev_features=empty,
        bev_semantic_logits=torch.zeros(B, 7, 4, 4),
        agent_boxes=boxes,
        agent_logits=logits,
        anchor=anchor,
    )


def test_matching_permutation_gives_zero_box_loss():
    # two GT agents in slots 0, 1 of 4; queries 3 and 1 predict them exactly (a permutation), 0 and 2 say empty
    gt = torch.zeros(1, 4, 5)
    gt[0, 0] = torch.tensor([10.0, 2.0, 0.3, 4.5, 1.9])
    gt[0, 1] = torch.tensor([-5.0, -8.0, -1.2, 5.0, 2.1])
    valid = torch.tensor([[True, True, False, False]])
    pred = torch.zeros(1, 4, 5)
    pred[0, 3], pred[0, 1] = gt[0, 0], gt[0, 1]
    pred[0, 0] = torch.tensor([30.0, 20.0, 0.0, 1.0, 1.0])  # far from both: decoys
    pred[0, 2] = torch.tensor([-14.0, 25.0, 0.0, 1.0, 1.0])
    logits = torch.tensor([[-4.0, 4.0, -4.0, 4.0]])
    weights = PerceptionLossWeights()

    assignment = match_agents(pred, logits, gt, valid, weights)[0]
    assert assignment[3] == 0 and assignment[1] == 1
    assert set(assignment[[0, 2]].tolist()) == {2, 3}  # the empty queries take the padding slots

    batch = {
        "target/agent_boxes": gt,
        "target/agent_valid": valid,
        "target/bev_semantic": torch.zeros(1, 4, 4, dtype=torch.uint8),
        "target/human_poses": torch.zeros(1, 8, 3),
    }
    losses = perception_losses(hand_made_features(pred, logits, torch.zeros(1, 8, 3)), batch, weights)
    assert losses["agent_box"].item() == 0.0
    # the class targets are (0, 1, 0, 1): every query's BCE is softplus(-4)
    expected = torch.nn.functional.softplus(torch.tensor(-4.0))
    assert losses["agent_class"].item() == pytest.approx(expected.item(), rel=1e-5)

    # a matched box off by 1 m in x and 0.5 in width: (1 + 0.5) / 2 GT agents
    pred[0, 1, 0] += 1.0
    pred[0, 1, 4] += 0.5
    losses = perception_losses(hand_made_features(pred, logits, torch.zeros(1, 8, 3)), batch, weights)
    assert losses["agent_box"].item() == pytest.approx(0.75)


def test_no_agents_box_loss_zero_and_class_targets_zero():
    gt, valid = torch.zeros(2, 3, 5), torch.zeros(2, 3, dtype=torch.bool)
    pred, logits = torch.randn(2, 3, 5), torch.full((2, 3), -3.0)
    batch = {
        "target/agent_boxes": gt,
        "target/agent_valid": valid,
        "target/bev_semantic": torch.zeros(2, 4, 4, dtype=torch.uint8),
        "target/human_poses": torch.zeros(2, 8, 3),
    }
    losses = perception_losses(
        hand_made_features(pred, logits, torch.zeros(2, 8, 3)), batch, PerceptionLossWeights()
    )
    assert losses["agent_box"].item() == 0.0
    assert losses["agent_class"].item() == pytest.approx(
        torch.nn.functional.softplus(torch.tensor(-3.0)).item()
    )


def test_imitation_zero_when_anchor_is_target():
    poses = torch.randn(2, 8, 3)
    batch = {
        "target/agent_boxes": torch.zeros(2, 3, 5),
        "target/agent_valid": torch.zeros(2, 3, dtype=torch.bool),
        "target/bev_semantic": torch.zeros(2, 4, 4, dtype=torch.uint8),
        "target/human_poses": poses,
    }
    features = hand_made_features(torch.zeros(2, 3, 5), torch.zeros(2, 3), poses.clone())
    losses = perception_losses(features, batch, PerceptionLossWeights())
    assert losses["imitation"].item() == 0.0
    features.anchor = poses + torch.tensor([0.0, 0.0, 0.3])
    assert perception_losses(features, batch, PerceptionLossWeights())["imitation"].item() == pytest.approx(
        0.1
    )


def test_gradients_reach_every_parameter():
    features = FeatureConfig()
    torch.manual_seed(0)
    model = PerceptionEncoder(tiny_config(features, command_embedding=True))
    batch = random_batch(features, 2)
    losses = perception_losses(run(model, batch), batch, PerceptionLossWeights())
    assert set(losses) == {"agent_class", "agent_box", "bev", "imitation", "total"}
    losses["total"].backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing


def test_tiny_overfit():
    # a 16 x 16 m grid with 4 agent slots keeps 150 steps near 2 s; the semantic target is a pixel-wise
    # function of the (random) input, so that it can be fitted at all, the other targets are fixed noise
    grid = BevGrid(x_range=(-8.0, 8.0), y_range=(-8.0, 8.0), resolution=1.0)
    features = FeatureConfig(
        inputs=InputConfig(grid=grid),
        targets=TargetConfig(grid=grid, max_agents=4, agent_x_range=grid.x_range, agent_y_range=grid.y_range),
    )
    torch.manual_seed(0)
    model = PerceptionEncoder(tiny_config(features, token_grid=(2, 2)))
    batch = random_batch(features, 2, seed=1)
    bev_input = batch["input/bev_input"]
    batch["target/bev_semantic"] = bev_input[:, 4] + 2 * bev_input[:, 5]  # classes 0 .. 3
    weights = PerceptionLossWeights()
    optimiser = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        total = perception_losses(run(model, batch), batch, weights)["total"]
        first = total.item() if first is None else first
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
    with torch.no_grad():
        last = perception_losses(run(model, batch), batch, weights)["total"].item()
    assert last <= first / 10, (first, last)
