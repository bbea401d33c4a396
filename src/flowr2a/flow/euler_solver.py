"""The Euler ODE solver of the flow, with classifier-free guidance and anchored starts (paper Sec.
"Inference", docs/method.md §4). It knows states, times and a decoder callable only: the model binds
its conditions and scene tokens into that callable (`flowr2a.models.flow_decoder.guided_decoder_fn`).

Each of the N proposals of a scene starts from a noisy anchor at its own t_init,
z_init = t_init * anchor + (1 - t_init) * eps, and is integrated to t = 1 under classifier-free guidance
v = v_null + w (v_cond - v_null).

One decoder call per Euler step. `decoder_fn(z, t, proposals, with_null)` takes the states z (B, M, 8, 4)
and times t (B, M) of the proposals whose indices (into the N of each scene) are `proposals` (B, M); with
with_null=True z and t hold 2M slots: [0, M) those proposals under their condition and [M, 2M) the same
states under the null condition, so both guidance branches are one batched forward. Keeping the conditions
out of `sample` keeps it a pure ODE solver that tests can drive with a fake decoder, and since the decoder
shares the scene's tokens across its proposal axis, doubling that axis costs no copies of the scene. With
cfg_scale = 1 the null branch is skipped.

Time grid. All proposals share the grid t_k = k / K, k = 0..K. A proposal with t_init takes
n = ceil(K (1 - t_init)) steps, on grid intervals K - n .. K - 1. Its first step is partial: it starts at
t_init itself (the decoder sees the time whose noise level z_init actually has, not the grid point below it)
and ends on the next grid point t_{K-n+1}, so it covers t_{K-n+1} - t_init <= 1 / K. Until then the proposal is
frozen and not computed: the proposals of each scene are ordered by t_init, so the active ones are a prefix
of every scene's row and a step runs the decoder on the longest active prefix of the batch only (with
t_init ~ U[0.5, 0.9] and K = 20 that skips about a third of the forwards of a naive loop). A step in which no
proposal is active is skipped without a forward. t_init = 1 gives n = 0: the anchor, exactly. t_init within
1e-4 / K of a grid point counts as on it, so float rounding of, e.g., 0.7 does not add a step of length
~1e-8.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from flowr2a.flow.path import interpolate, velocity_from_x

# decoder_fn(z (B, S, 8, 4), t (B, S), proposals (B, M) long, with_null) -> x_pred (B, S, 8, 4), where
# S = 2M if with_null else M.
DecoderFn = Callable[[Tensor, Tensor, Tensor, bool], Tensor]

GRID_TOLERANCE = 1e-4  # in steps: how close to a grid point t_init must be to count as on it


def num_euler_steps(t_init: Tensor, num_steps: int) -> Tensor:
    """ceil(K (1 - t_init)) per proposal, (B, N) long, with the grid tolerance."""
    steps = torch.ceil(num_steps * (1 - t_init.double()) - GRID_TOLERANCE)
    return steps.clamp(0, num_steps).long()


def sample(
    decoder_fn: DecoderFn,
    anchor: Tensor,
    t_init: Tensor,
    num_steps: int,
    cfg_scale: float,
    generator: torch.Generator | None = None,
) -> Tensor:
    """anchor (B, 8, 4) normalised, t_init (B, N) -> proposals (B, N, 8, 4) normalised."""
    if num_steps < 1:
        raise ValueError(f"num_steps={num_steps} must be >= 1")
    B, N = t_init.shape
    t_init = t_init.to(anchor.dtype)
    with_null = cfg_scale != 1.0

    # 1. Anchored start: the forward process applied to the anchor at each proposal's own t_init.
    eps = torch.randn((B, N, *anchor.shape[1:]), generator=generator, dtype=anchor.dtype).to(anchor.device)
    # Ordered by t_init (earliest start first), so that the active proposals are a prefix of each row.
    order = torch.argsort(t_init, dim=1, stable=True)  # (B, N) proposal index of each slot
    t_init = torch.gather(t_init, 1, order)
    eps = torch.gather(eps, 1, order[..., None, None].expand_as(eps))
    z = interpolate(anchor[:, None], eps, t_init)  # (B, N, 8, 4)

    # 2. Euler steps on the shared grid; proposal p is active on steps k >= K - n_p.
    first_step = num_steps - num_euler_steps(t_init, num_steps).to(anchor.device)  # (B, N), ascending
    for k in range(math.floor(first_step.min().item()), num_steps):
        M = int((first_step <= k).sum(1).max())  # the longest active prefix of the batch
        zk, tk_init, first = z[:, :M], t_init[:, :M], first_step[:, :M]
        active = first <= k  # (B, M)
        # The first step of a proposal starts at its t_init; later ones at the grid point.
        t = torch.where(first == k, tk_init, torch.full_like(tk_init, k / num_steps))  # (B, M)
        t_next = (k + 1) / num_steps

        # 3. One forward for both branches: [conditional states, null states] along the proposal axis.
        if with_null:
            x_both = decoder_fn(torch.cat([zk, zk], dim=1), torch.cat([t, t], dim=1), order[:, :M], True)
            x_cond, x_null = x_both[:, :M], x_both[:, M:]  # (B, M, 8, 4) each
        else:
            x_cond = decoder_fn(zk, t, order[:, :M], False)  # (B, M, 8, 4)

        # 4. Guided velocity, exact conversion (no clip at inference). Written as v_cond + (w - 1)(v_cond -
        # v_null), which is the paper's v_null + w (v_cond - v_null) but equals v_cond bit for bit at w = 1.
        # Frozen proposals of the prefix are evaluated at the grid time (< 1, so finite) and discarded.
        v = velocity_from_x(x_cond, zk, t)
        if with_null:
            v = v + (cfg_scale - 1.0) * (v - velocity_from_x(x_null, zk, t))
        dt = (t_next - t)[..., None, None]  # (B, M, 1, 1)
        z = torch.cat([torch.where(active[..., None, None], zk + dt * v, zk), z[:, M:]], dim=1)
    return torch.empty_like(z).scatter_(1, order[..., None, None].expand_as(z), z)  # back to proposal order
