"""The trajectory codec, the flow loss, the flow decoder and the anchored CFG Euler solver."""

import math

import pytest
import torch

from flowr2a.flow.euler_solver import num_euler_steps, sample
from flowr2a.flow.path import flow_loss, interpolate, velocity_from_x
from flowr2a.flow.trajectory_codec import TrajectoryCodec
from flowr2a.models.flow_decoder import FlowDecoder, FlowDecoderConfig, guided_decoder_fn
from flowr2a.models.sampling_config import SamplingConfig


def random_poses(generator, *shape):
    x = torch.rand((*shape, 8), generator=generator) * 56.9 - 1.2
    y = torch.rand((*shape, 8), generator=generator) * 46 - 20
    heading = (torch.rand((*shape, 8), generator=generator) * 2 - 1) * (math.pi - 1e-3)
    return torch.stack([x, y, heading], dim=-1)  # (..., 8, 3)


def scene_tokens(generator, B=2, T=5, A=3, d=64):
    return torch.randn(B, T, d, generator=generator), torch.randn(B, A, d, generator=generator)


@pytest.fixture
def one_thread():
    """Tiny matmuls run faster on one thread than split across a shared, busy CPU."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# --- codec -------------------------------------------------------------------------------------------


def test_codec_round_trip_and_range():
    codec = TrajectoryCodec()
    poses = random_poses(torch.Generator().manual_seed(0), 4, 6)
    encoded = codec.encode(poses)
    assert encoded.shape == (4, 6, 8, 4)
    assert encoded[..., :2].abs().max() <= 2.0 + 1e-6
    torch.testing.assert_close(codec.decode(encoded), poses, atol=1e-5, rtol=0)
    corners = torch.tensor([[-1.2, -20.0, 0.0], [55.7, 26.0, 0.0]]).expand(8, 2, 3).transpose(0, 1)
    torch.testing.assert_close(codec.encode(corners)[:, 0, :2], torch.tensor([[-2.0, -2.0], [2.0, 2.0]]))


def test_codec_rejects_bad_span():
    with pytest.raises(ValueError, match="x_span=0"):
        TrajectoryCodec(x_span=0)


# --- path and loss -----------------------------------------------------------------------------------


def test_flow_loss_is_zero_for_perfect_x_prediction_including_clipped_times():
    g = torch.Generator().manual_seed(1)
    x, eps = torch.randn(3, 5, 8, 4, generator=g), torch.randn(3, 5, 8, 4, generator=g)
    t = torch.rand(3, 5, generator=g)
    t[0] = torch.linspace(0.96, 0.999, 5)  # inside the clipped range
    assert flow_loss(x, x, eps, t).item() == 0.0
    assert flow_loss(x + 0.1, x, eps, t).item() > 0.0


def test_unclipped_velocity_is_x_minus_eps():
    g = torch.Generator().manual_seed(2)
    x, eps = torch.randn(2, 3, 8, 4, generator=g), torch.randn(2, 3, 8, 4, generator=g)
    t = torch.rand(2, 3, generator=g) * 0.9
    torch.testing.assert_close(velocity_from_x(x, interpolate(x, eps, t), t), x - eps)


# --- decoder -----------------------------------------------------------------------------------------


def test_decoder_shapes_and_proposals_share_context(one_thread):
    g = torch.Generator().manual_seed(3)
    torch.manual_seed(3)
    decoder = FlowDecoder(FlowDecoderConfig()).eval()
    for p in decoder.parameters():  # leave the zero init so the output depends on its inputs
        torch.nn.init.normal_(p, std=0.1)
    B, N = 2, 4
    context, agents = scene_tokens(g, B)
    z = torch.randn(B, N, 8, 4, generator=g)
    t = torch.rand(B, N, generator=g)
    cond = torch.randn(B, N, 64, generator=g)
    z[:, 2], t[:, 2], cond[:, 2] = z[:, 0], t[:, 0], cond[:, 0]  # slot 2 repeats slot 0
    out = decoder(z, t, cond, context, agents)
    assert out.shape == (B, N, 8, 4)
    torch.testing.assert_close(out[:, 2], out[:, 0], atol=1e-6, rtol=0)
    assert not torch.allclose(out[:, 1], out[:, 0])
    assert not torch.allclose(out[0, 0], out[1, 0])  # different scenes, different outputs
    alone = decoder(z[:, 1:2], t[:, 1:2], cond[:, 1:2], context, agents)  # no leak across proposals
    torch.testing.assert_close(alone[:, 0], out[:, 1], atol=1e-5, rtol=0)


def test_decoder_projects_context_width():
    cfg = FlowDecoderConfig(d_context=24)
    out = FlowDecoder(cfg)(
        torch.randn(1, 3, 8, 4),
        torch.rand(1, 3),
        torch.randn(1, 3, 64),
        torch.randn(1, 7, 24),
        torch.randn(1, 2, 24),
    )
    assert out.shape == (1, 3, 8, 4)


# --- Euler solver ------------------------------------------------------------------------------------


class FakeDecoder:
    """x_pred = z + (1 - t) * c, i.e. velocity c; records each call's inputs."""

    def __init__(self, c_high=1.0, c_null=None):
        self.c_high, self.c_null = c_high, c_high if c_null is None else c_null
        self.calls = []

    def __call__(self, z, t, proposals, with_null):
        self.calls.append((z.clone(), t.clone(), proposals.clone(), with_null))
        N = z.shape[1] // 2 if with_null else z.shape[1]
        c = torch.full_like(t, self.c_high)
        if with_null:
            c[:, N:] = self.c_null
        return z + (1 - t)[..., None, None] * c[..., None, None]


def start_states(anchor, t_init, seed):
    """z_init = t_init anchor + (1 - t_init) eps, with eps drawn as `sample` draws it from a seeded generator."""
    eps = torch.randn((*t_init.shape, *anchor.shape[1:]), generator=torch.Generator().manual_seed(seed))
    return interpolate(anchor[:, None], eps, t_init)


def test_sampling_config_validation_names_key_and_value():
    with pytest.raises(ValueError, match="num_steps=0"):
        SamplingConfig(num_steps=0)
    with pytest.raises(ValueError, match="num_proposals=0"):
        SamplingConfig(num_proposals=0)
    with pytest.raises(ValueError, match="t_min=0.9"):
        SamplingConfig(t_min=0.9, t_max=0.5)
    with pytest.raises(ValueError, match="s_max=1.5"):
        SamplingConfig(s_max=1.5)
    score, t_init = SamplingConfig(num_proposals=7).draw_controls(3, torch.Generator().manual_seed(0))
    assert score.shape == t_init.shape == (3, 7)
    assert score.min() >= 0.9 and score.max() <= 1.0 and t_init.min() >= 0.5 and t_init.max() <= 0.9


def test_t_init_one_returns_anchor_exactly():
    anchor = torch.randn(2, 8, 4, generator=torch.Generator().manual_seed(4))
    fake = FakeDecoder()
    out = sample(fake, anchor, torch.ones(2, 3), num_steps=10, cfg_scale=5.0)
    assert torch.equal(out, anchor[:, None].expand(2, 3, 8, 4))
    assert fake.calls == []


def test_each_proposal_gets_ceil_k_one_minus_t_init_updates():
    K = 10
    t_init = torch.tensor([[0.0, 0.05, 0.33, 0.5, 0.7, 0.77, 0.95, 0.999, 1.0]])
    expected = [10, 10, 7, 5, 3, 3, 1, 1, 0]  # ceil(K (1 - t_init)), grid points counted as on the grid
    assert num_euler_steps(t_init, K).tolist() == [expected]
    fake = FakeDecoder(c_high=1.0)
    anchor = torch.zeros(1, 8, 4)
    out = sample(fake, anchor, t_init, num_steps=K, cfg_scale=1.0, generator=torch.Generator().manual_seed(5))
    # A proposal is updated in the calls that see it at a time >= its t_init (frozen ones of the computed
    # prefix are evaluated at the grid time below it, and discarded).
    updates = torch.zeros(t_init.shape[1], dtype=torch.long)
    for _, t, proposals, _ in fake.calls:
        running = t[0] >= t_init[0, proposals[0]] - 1e-6
        updates[proposals[0][running]] += 1
    assert updates.tolist() == expected
    # The partial first step starts at t_init: velocity 1 integrated over [t_init, 1] adds exactly 1 - t_init.
    z_init = start_states(anchor, t_init, seed=5)
    torch.testing.assert_close(out - z_init, (1 - t_init)[..., None, None].expand_as(out), atol=1e-6, rtol=0)
    # Frozen proposals are not computed: at step k = 2 only the two proposals that have started are in the
    # call; the t = 0.33 proposal (first step 3) joins at k = 3 and its first step runs from t_init.
    assert fake.calls[2][2][0].tolist() == [0, 1]
    assert fake.calls[3][1][0, 2].item() == pytest.approx(0.33)


def test_one_decoder_forward_per_step_regardless_of_n():
    anchor = torch.zeros(2, 8, 4)
    for n in (1, 60):
        fake = FakeDecoder()
        sample(fake, anchor, torch.zeros(2, n), num_steps=7, cfg_scale=5.0)
        assert len(fake.calls) == 7
        assert all(z.shape == (2, 2 * n, 8, 4) and with_null for z, _, _, with_null in fake.calls)


def test_cfg_scale_one_equals_conditional_only_and_guidance_follows_formula(one_thread):
    g = torch.Generator().manual_seed(6)
    torch.manual_seed(6)
    decoder = FlowDecoder(FlowDecoderConfig()).eval()
    for p in decoder.parameters():
        torch.nn.init.normal_(p, std=0.1)
    B, N = 2, 5
    context, agents = scene_tokens(g, B)
    cond_high, cond_null = torch.randn(B, N, 64, generator=g), torch.zeros(B, N, 64)
    anchor = torch.randn(B, 8, 4, generator=g)
    t_init = torch.rand(B, N, generator=g) * 0.8
    fn = guided_decoder_fn(decoder, cond_high, cond_null, context, agents)
    with torch.no_grad():
        guided = sample(fn, anchor, t_init, 10, cfg_scale=1.0, generator=torch.Generator().manual_seed(0))
        only_high = sample(
            lambda z, t, proposals, _: decoder(
                z, t, cond_high.gather(1, proposals[..., None].expand(-1, -1, 64)), context, agents
            ),
            anchor,
            t_init,
            10,
            cfg_scale=1.0,
            generator=torch.Generator().manual_seed(0),
        )
    assert torch.equal(guided, only_high)
    # w = 3 with velocities 1 (r_high) and -1 (null): v = -1 + 3 (1 - -1) = 5 over [t_init, 1].
    fake = FakeDecoder(c_high=1.0, c_null=-1.0)
    out = sample(
        fake, torch.zeros(1, 8, 4), torch.tensor([[0.0, 0.45]]), 10, 3.0, torch.Generator().manual_seed(1)
    )
    z_init = start_states(torch.zeros(1, 8, 4), torch.tensor([[0.0, 0.45]]), seed=1)
    torch.testing.assert_close(
        out - z_init, 5 * torch.tensor([1.0, 0.55])[None, :, None, None].expand_as(out)
    )


def test_decoder_overfits_fixed_condition_and_sampling_lands_on_it(one_thread):
    torch.manual_seed(7)
    g = torch.Generator().manual_seed(7)
    d = 32  # smaller than the default so 200 steps stay within a few seconds on a shared CPU
    cfg = FlowDecoderConfig(d_model=d, num_heads=2, d_time=d, d_cond=d, d_context=d, agent_dropout=0.0)
    decoder = FlowDecoder(cfg)
    B, N = 1, 16
    context, agents = scene_tokens(g, B, d=d)
    cond = torch.randn(1, 1, d, generator=g).expand(B, N, d)
    target = TrajectoryCodec().encode(random_poses(g, 1, 1))[0, 0]  # (8, 4)
    x = target.expand(B, N, 8, 4)
    opt = torch.optim.Adam(decoder.parameters(), lr=3e-3)
    losses = []
    for _ in range(200):
        eps, t = torch.randn(B, N, 8, 4), torch.rand(B, N)
        loss = flow_loss(decoder(interpolate(x, eps, t), t, cond, context, agents), x, eps, t)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    first, last = sum(losses[:10]) / 10, sum(losses[-20:]) / 20
    assert last < first / 10, (first, last)
    decoder.eval()
    fn = guided_decoder_fn(decoder, cond, torch.zeros_like(cond), context, agents)
    with torch.no_grad():
        out = sample(fn, torch.zeros(B, 8, 4), torch.zeros(B, N), 10, 1.0, torch.Generator().manual_seed(8))
    assert (out - target).abs().mean() < 0.1, (out - target).abs().mean()
