"""The selector loss L_sel = sum_k L_k (paper App. "Mode Selector", Training Loss): BCE on the subscore
heads and on ego_area, MSE on ttc_time.

Labels are the dataset's per-draw metrics (`selector/<metric>` in a batch; the bare `<metric>` is also
accepted), per trajectory (B, P):
- `nc` in {0, 0.5, 1}: BCE against [nc == 1], i.e. 0.5 -> 0 as GTRS does ("three-to-two classes"): an
  at-fault-free but non-ideal collision counts as a collision for the selector;
- `dac`, `hc` in {0, 1} (a negative label masks the entry out, as the reference does for C);
- `ttc`: stage 1, the binary label; stage 2, the continuous `ttc_label(ttc_time)`;
- `ep` in [0, 1]: BCE with soft targets (the paper supervises all subscore heads with BCE; its optimum is
  the target itself, so the head stays a calibrated probability for the final score);
- stage 2: `ttc_time` (B, P, 40) seconds, MSE on ttc_time / 1.5; `ego_area` (B, P, 8, 2) bool, BCE.

Not copied from the reference code: its 2 x pairwise margin ranking loss on the TTC logits and its weight 2
on the ego-area term; the paper states a plain sum.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

BINARY_HEADS = ("dac", "ep", "hc")


def ttc_label(ttc_time: Tensor, bound: float) -> Tensor:
    """Continuous TTC label min(ttc_min, t_bound) / t_bound: (..., 40) seconds -> (...,).

    0 at a collision, 1 when none is projected within t_bound. Our ttc_time is capped at 1.5 s, so with the
    paper's t_bound = 2 s the label lies in [0, 0.75]: a collision-free trajectory gets 0.75, not 1.
    """
    return ttc_time.float().amin(dim=-1).clamp(max=bound) / bound


def _label(labels: dict[str, Tensor], name: str) -> Tensor:
    for key in (f"selector/{name}", name):
        if key in labels:
            return labels[key].float()
    raise KeyError(f"selector labels lack '{name}' (or 'selector/{name}'); have {sorted(labels)}")


def _bce(logits: Tensor, target: Tensor) -> Tensor:
    valid = target >= 0  # negative labels mark entries without a label
    if valid.all():
        return F.binary_cross_entropy_with_logits(logits, target)
    loss = F.binary_cross_entropy_with_logits(logits, target.clamp(min=0), reduction="none")
    return (loss * valid).sum() / valid.sum().clamp(min=1)


def selector_losses(
    predictions: dict[str, Tensor],
    labels: dict[str, Tensor],
    stage2: bool,
    *,
    ttc_bound: float,
    ttc_time_cap: float,
) -> dict[str, Tensor]:
    """Per-head losses (means over trajectories) and their sum `total`.

    ttc_bound: the paper's t_bound (s) of the continuous TTC label (`losses.selector_ttc_bound`);
    ttc_time_cap: the simulator's ttc_time cap (s, `sim.ttc_time_horizon`), the scale of the regression.
    """
    losses = {"nc": _bce(predictions["nc"], (_label(labels, "nc") == 1.0).float())}
    for name in BINARY_HEADS:
        losses[name] = _bce(predictions[name], _label(labels, name))
    if stage2:
        ttc_time = _label(labels, "ttc_time")  # (B, P, 40) s
        losses["ttc"] = _bce(predictions["ttc"], ttc_label(ttc_time, ttc_bound))
        losses["ttc_time"] = F.mse_loss(predictions["ttc_time"], ttc_time / ttc_time_cap)
        losses["ego_area"] = _bce(predictions["ego_area"], _label(labels, "ego_area"))
    else:
        losses["ttc"] = _bce(predictions["ttc"], _label(labels, "ttc"))
    losses["total"] = torch.stack(list(losses.values())).sum()
    return losses
