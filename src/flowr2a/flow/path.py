"""The linear probability path and the x-prediction velocity loss (paper Sec. Method, JiT).

Time runs from noise (t = 0) to data (t = 1): z_t = t x + (1 - t) eps, so the true velocity is
dz/dt = x - eps = (x - z_t) / (1 - t). The decoder predicts the clean x; the loss compares velocities.
"""

from __future__ import annotations

from torch import Tensor


def _expand_time(t: Tensor, like: Tensor) -> Tensor:
    """(B, N) -> (B, N, 1, 1) so t broadcasts over the waypoint and pose dims of `like`."""
    return t.reshape(*t.shape, *([1] * (like.dim() - t.dim())))


def interpolate(x: Tensor, eps: Tensor, t: Tensor) -> Tensor:
    """z_t = t x + (1 - t) eps. x, eps (B, N, 8, 4); t (B, N) -> (B, N, 8, 4)."""
    t = _expand_time(t, x)  # (B, N, 1, 1)
    return t * x + (1 - t) * eps


def velocity_from_x(x_pred: Tensor, z_t: Tensor, t: Tensor, min_denominator: float = 0.0) -> Tensor:
    """v = (x_pred - z_t) / max(1 - t, min_denominator). x_pred, z_t (B, N, 8, 4); t (B, N).

    min_denominator = 0 is the exact conversion the Euler solver uses (it never evaluates at t = 1).
    """
    denominator = (1 - _expand_time(t, z_t)).clamp_min(min_denominator)  # (B, N, 1, 1)
    return (x_pred - z_t) / denominator


def flow_loss(x_pred: Tensor, x: Tensor, eps: Tensor, t: Tensor, min_denominator: float = 0.05) -> Tensor:
    """MSE between the velocity of x_pred and the true velocity, over all elements -> scalar.

    With t ~ U(0, 1) some t come arbitrarily close to 1, where 1 / (1 - t) explodes: the loss weight on the
    x error is 1 / (1 - t)^2. Clipping the denominator caps that weight at 1 / min_denominator^2 (400).
    The target uses the same clipped conversion of the true x, so for t < 1 - min_denominator it is exactly
    x - eps, and above it the clip only caps the weight instead of biasing the target: a perfect x_pred still
    scores 0. The clip belongs to the loss only: at inference the Euler solver never evaluates t = 1 and its
    last step must land exactly on x_pred, which a clipped denominator would not do.
    """
    z_t = interpolate(x, eps, t)  # (B, N, 8, 4)
    v_pred = velocity_from_x(x_pred, z_t, t, min_denominator)
    v_true = velocity_from_x(x, z_t, t, min_denominator)  # == x - eps where unclipped
    return (v_pred - v_true).pow(2).mean()
