"""Perception losses: NAVSIM Transfuser's agent, BEV semantic and imitation terms (docs/method.md §2).

Agents are matched to ground truth as in Transfuser's `_agent_loss`: per sample, a Hungarian assignment
of the A queries to the A target slots (valid and padding) on the cost
    match_class * BCE(logit_q, valid_g) + match_xy * valid_g * L1(xy_q, xy_g),
so a padding slot costs only "this query says no agent" and a query is pulled towards a real agent only
when that beats leaving it empty. Then:
  agent_class: BCE over all queries, target 1 for a query matched to a valid agent, else 0 (mean);
  agent_box:   L1 over the matched (query, valid agent) pairs, summed over the 5 box dims, divided by the
               number of valid agents in the batch (at least 1);
  bev:         cross-entropy of the BEV semantic logits (mean over pixels);
  imitation:   L1 of the anchor to the human trajectory, heading included (mean).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from flowr2a.models.perception import SceneFeatures


@dataclass(frozen=True)
class PerceptionLossWeights:
    agent_class: float = 10.0
    agent_box: float = 1.0
    bev: float = 14.0  # DiffusionDrive and FlowR2A (Transfuser: 10)
    imitation: float = 10.0
    match_class: float = 10.0  # Hungarian cost weights (Transfuser reuses the loss weights)
    match_xy: float = 1.0


@torch.no_grad()
def match_agents(
    pred_boxes: Tensor,
    pred_logits: Tensor,
    gt_boxes: Tensor,
    gt_valid: Tensor,
    weights: PerceptionLossWeights,
) -> Tensor:
    """(B, Q, 5), (B, Q), (B, G, 5), (B, G) -> (B, Q) index of the target slot each query is matched to,
    -1 where a query is unmatched (only when Q > G)."""
    B, Q = pred_logits.shape
    valid = gt_valid.float()[:, None, :]  # (B, 1, G)
    logits = pred_logits.float()[:, :, None].expand(-1, -1, valid.shape[-1])  # (B, Q, G)
    class_cost = F.binary_cross_entropy_with_logits(logits, valid.expand_as(logits), reduction="none")
    xy_cost = torch.cdist(pred_boxes[..., :2].float(), gt_boxes[..., :2].float(), p=1) * valid  # (B, Q, G)
    cost = (weights.match_class * class_cost + weights.match_xy * xy_cost).cpu().numpy()
    assignment = torch.full((B, Q), -1, dtype=torch.long)
    for b in range(B):
        rows, cols = linear_sum_assignment(cost[b])
        assignment[b, torch.from_numpy(rows)] = torch.from_numpy(cols)
    return assignment.to(pred_logits.device)


def agent_losses(
    features: SceneFeatures, gt_boxes: Tensor, gt_valid: Tensor, weights: PerceptionLossWeights
) -> tuple[Tensor, Tensor]:
    """Class BCE and box L1 after Hungarian matching (module docstring)."""
    pred_boxes, pred_logits = features.agent_boxes, features.agent_logits  # (B, Q, 5), (B, Q)
    assignment = match_agents(pred_boxes, pred_logits, gt_boxes, gt_valid, weights)  # (B, Q)
    matched = assignment >= 0
    slot = assignment.clamp(min=0)
    matched_boxes = torch.gather(gt_boxes, 1, slot[..., None].expand(-1, -1, gt_boxes.shape[-1]))  # (B, Q, 5)
    is_agent = (torch.gather(gt_valid, 1, slot) & matched).float()  # (B, Q)

    class_loss = F.binary_cross_entropy_with_logits(pred_logits, is_agent)
    box_l1 = (pred_boxes - matched_boxes).abs().sum(-1) * is_agent  # (B, Q)
    box_loss = box_l1.sum() / gt_valid.sum().clamp(min=1)
    return class_loss, box_loss


def perception_losses(
    features: SceneFeatures, batch: dict[str, Tensor], weights: PerceptionLossWeights
) -> dict[str, Tensor]:
    """`agent_class`, `agent_box`, `bev`, `imitation` and their weighted sum `total` (scalars)."""
    agent_class, agent_box = agent_losses(
        features, batch["target/agent_boxes"], batch["target/agent_valid"].bool(), weights
    )
    bev = F.cross_entropy(features.bev_semantic_logits, batch["target/bev_semantic"].long())
    imitation = F.l1_loss(features.anchor, batch["target/human_poses"])
    total = (
        weights.agent_class * agent_class
        + weights.agent_box * agent_box
        + weights.bev * bev
        + weights.imitation * imitation
    )
    return {
        "agent_class": agent_class,
        "agent_box": agent_box,
        "bev": bev,
        "imitation": imitation,
        "total": total,
    }
