"""Mode selector: head shapes, the BEV waypoint-sampling coordinate map, the final score, the losses and a
tiny overfit."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from flowr2a.data.raster import BevGrid
from flowr2a.models.selector import (
    ModeSelector,
    SelectorConfig,
    final_score,
    sample_bev,
    select,
    waypoint_grid,
)
from flowr2a.models.selector_losses import selector_losses, ttc_label

TTC_SCALES = {"ttc_bound": 2.0, "ttc_time_cap": 1.5}  # the paper's t_bound, our simulator's ttc_time cap

B, P, T, A = 2, 5, 7, 4


@pytest.fixture(autouse=True)
def one_thread():
    """These tensors are tiny: on a shared CPU, intra-op threads cost far more in contention than they
    save (a 2-thread overfit step measured ~1.5 s against ~20 ms on one thread)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _scene(config: SelectorConfig, b: int = B, p: int = P, hw: tuple[int, int] = (16, 16)):
    g = torch.Generator().manual_seed(0)
    xy = torch.rand(b, p, 8, 2, generator=g) * torch.tensor([40.0, 40.0]) - torch.tensor([5.0, 20.0])
    heading = torch.rand(b, p, 8, 1, generator=g) - 0.5
    trajectories = torch.cat([xy, heading], dim=-1)  # (B, P, 8, 3)
    context = torch.randn(b, T, config.d_context, generator=g)
    agents = torch.randn(b, A, config.d_context, generator=g)
    bev = torch.randn(b, config.d_bev, *hw, generator=g)
    return trajectories, context, agents, bev


@pytest.mark.parametrize("stage2", [False, True])
def test_head_shapes(stage2):
    config = SelectorConfig(stage2_heads=stage2)
    out = ModeSelector(config)(*_scene(config))
    expected = {k: (B, P) for k in ("nc", "dac", "ttc", "ep", "hc")}
    if stage2:
        expected |= {"ttc_time": (B, P, 40), "ego_area": (B, P, 8, 2)}
    assert {k: tuple(v.shape) for k, v in out.items()} == expected
    assert select(final_score(out, {"ep": 1.0, "ttc": 1.0, "hc": 1.0})).shape == (B,)


def test_rejects_bad_trajectory_shape():
    config = SelectorConfig()
    trajectories, context, agents, bev = _scene(config)
    with pytest.raises(ValueError, match="expected"):
        ModeSelector(config)(trajectories[..., :6, :], context, agents, bev)


def test_grid_matches_raster_pixel_centres():
    """Sampling a map whose channels hold each pixel's own (x, y) centre returns the waypoint's (x, y)."""
    config = SelectorConfig()  # x [-16, 48], y [-32, 32]
    grid = BevGrid(x_range=config.x_range, y_range=config.y_range, resolution=1.0)
    rows, cols = np.meshgrid(np.arange(64), np.arange(64), indexing="ij")
    x, y = grid.pixel_centres(rows, cols)  # (64, 64) each
    bev = torch.tensor(np.stack([x, y]), dtype=torch.float64)[None]  # (1, 2, 64, 64)
    # Exact at pixel centres and, because the map is affine in (row, col), anywhere between them.
    points = torch.tensor(
        [[47.5, 31.5], [-15.5, -31.5], [0.5, -0.5], [10.5, 3.5], [12.3, -7.9]], dtype=torch.float64
    )
    sampled = sample_bev(bev, points[None, None], config)  # (1, 1, 5, 2)
    torch.testing.assert_close(sampled[0, 0], points)
    # The image corners map to grid_sample's corners: front-left is (u, v) = (-1, -1).
    corners = waypoint_grid(torch.tensor([[48.0, 32.0], [-16.0, -32.0]]), config.x_range, config.y_range)
    torch.testing.assert_close(corners, torch.tensor([[-1.0, -1.0], [1.0, 1.0]]))


def test_hot_cell_is_read_by_a_trajectory_through_it():
    config = SelectorConfig(d_bev=1)
    grid = BevGrid(x_range=config.x_range, y_range=config.y_range, resolution=1.0)
    bev = torch.zeros(1, 1, 64, 64)
    row, col = 28, 40  # pixel centre x = 48 - 28.5 = 19.5 m ahead, y = 32 - 40.5 = -8.5 m (right)
    bev[0, 0, row, col] = 1.0
    cx, cy = grid.pixel_centres(row, col)
    assert (cx, cy) == (19.5, -8.5)
    through = torch.tensor([[cx - 10.0, cy], [cx, cy], [cx + 10.0, cy]])  # passes the hot cell's centre
    mirrored = torch.tensor([[cx, -cy], [cy, cx], [-cx, cy]])  # y flipped, x/y swapped, x flipped
    far = torch.tensor([[0.0, 20.0], [30.0, 25.0], [40.0, -30.0]])
    sampled = sample_bev(bev, torch.stack([through, mirrored, far])[None], config)[0, ..., 0]  # (3, 3)
    torch.testing.assert_close(sampled[0], torch.tensor([0.0, 1.0, 0.0]))
    torch.testing.assert_close(sampled[1:], torch.zeros(2, 3))
    # And the full model's output depends on it: the same trajectory with and without the hot cell.
    model = ModeSelector(config).eval()
    trajectories = torch.zeros(1, 2, 8, 3)
    trajectories[0, 0, :, :2] = torch.tensor([cx, cy])  # all waypoints on the hot cell
    trajectories[0, 1, :, :2] = far[0]
    context, agents = torch.randn(1, 3, config.d_context), torch.randn(1, 2, config.d_context)
    hot, cold = model(trajectories, context, agents, bev), model(trajectories, context, agents, bev * 0)
    assert not torch.allclose(hot["ep"][0, 0], cold["ep"][0, 0])
    torch.testing.assert_close(hot["ep"][0, 1], cold["ep"][0, 1])


def test_final_score_formula():
    logit = lambda p: torch.logit(torch.tensor([p]))
    predictions = {"nc": logit(0.9), "dac": logit(0.8), "ep": logit(0.5), "ttc": logit(0.6), "hc": logit(0.7)}
    torch.testing.assert_close(
        final_score(predictions, {"ep": 1.0, "ttc": 1.0, "hc": 1.0}), torch.tensor([0.72 * 1.8])
    )
    torch.testing.assert_close(
        final_score(predictions, {"ep": 5.0, "ttc": 5.0, "hc": 2.0}), torch.tensor([0.72 * 6.9])
    )
    with pytest.raises(ValueError, match="nc"):
        final_score(predictions, {"nc": 1.0})
    assert select(torch.tensor([[0.1, 0.9, 0.3], [0.5, 0.2, 0.4]])).tolist() == [1, 0]


def _labels(b: int, p: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    bits = lambda *shape: torch.randint(0, 2, (b, p, *shape), generator=g)
    return {
        "selector/nc": torch.randint(0, 3, (b, p), generator=g).float() / 2,
        "selector/dac": bits().to(torch.uint8),
        "selector/ttc": bits().float(),
        "selector/ep": bits().float(),  # hard targets here so that a perfect prediction has zero BCE
        "selector/hc": bits().bool(),
        "selector/ttc_time": torch.randint(0, 16, (b, p, 40), generator=g).float() / 10,
        "selector/ego_area": bits(8, 2).bool(),
    }


def _perfect(labels: dict[str, torch.Tensor], stage2: bool) -> dict[str, torch.Tensor]:
    """Logits of +-30 for the binary targets, the exact regression, logit(label) for soft TTC."""
    hard = lambda x: (x.float() * 2 - 1) * 30
    out = {k: hard(labels[f"selector/{k}"]) for k in ("dac", "ep", "hc", "ttc")}
    out["nc"] = hard(labels["selector/nc"] == 1)
    if stage2:
        out["ttc"] = torch.logit(ttc_label(labels["selector/ttc_time"], 2.0), eps=1e-6)
        out["ttc_time"] = labels["selector/ttc_time"] / 1.5
        out["ego_area"] = hard(labels["selector/ego_area"])
    return out


def test_ttc_label():
    ttc_time = torch.full((2, 40), 1.5)
    ttc_time[1, 7] = 0.3
    torch.testing.assert_close(ttc_label(ttc_time, 2.0), torch.tensor([0.75, 0.15]))  # our 1.5 s cap -> <= 0.75
    torch.testing.assert_close(ttc_label(torch.full((40,), 3.0), 2.0), torch.tensor(1.0))


@pytest.mark.parametrize("stage2", [False, True])
def test_losses_vanish_for_perfect_predictions(stage2):
    labels = _labels(3, 6)
    perfect = selector_losses(_perfect(labels, stage2), labels, stage2=stage2, **TTC_SCALES)
    expected = {"nc", "dac", "ttc", "ep", "hc", "total"} | ({"ttc_time", "ego_area"} if stage2 else set())
    assert set(perfect) == expected
    for name, value in perfect.items():
        if not (stage2 and name in ("ttc", "total")):
            assert value < 1e-6, name
    if stage2:  # a soft target's BCE optimum is its entropy, not zero
        q = ttc_label(labels["selector/ttc_time"], 2.0)
        entropy = F.binary_cross_entropy(q, q)
        torch.testing.assert_close(perfect["ttc"], entropy)
    wrong = selector_losses(
        {k: -v for k, v in _perfect(labels, stage2).items()}, labels, stage2=stage2, **TTC_SCALES
    )
    for name in expected:
        assert wrong[name] > perfect[name] + 0.1, name


def test_nc_half_counts_as_collision():
    labels = _labels(1, 3)
    labels["selector/nc"] = torch.tensor([[0.0, 0.5, 1.0]])
    predictions = _perfect(labels, stage2=False)
    predictions["nc"] = torch.tensor([[-30.0, -30.0, 30.0]])
    assert selector_losses(predictions, labels, stage2=False, **TTC_SCALES)["nc"] < 1e-6


def test_tiny_overfit():
    torch.manual_seed(0)
    config = SelectorConfig(d_model=64, stage2_heads=False)
    model = ModeSelector(config)
    inputs = _scene(config, b=2, p=16)
    labels = _labels(2, 16, seed=1)
    optimiser = torch.optim.Adam(model.parameters(), lr=2e-3)
    start = time.perf_counter()
    first = None
    for _ in range(300):
        loss = selector_losses(model(*inputs), labels, stage2=False, **TTC_SCALES)["total"]
        first = loss.item() if first is None else first
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if loss.item() < first / 10:
            break
    assert loss.item() < first / 10, (first, loss.item())
    assert time.perf_counter() - start < 10.0
