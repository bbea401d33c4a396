"""FlowR2A's inference knobs (conf/sampling/, and conf/sampling@stage2_sampling for the proposals stage 2
trains the selector on): the Euler solver's steps and CFG scale, the N proposals' r_high and t_init ranges,
the guided rewards and the selector's aggregation weights. Not part of the trained model."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from flowr2a.models.selector import check_weights


@dataclass(frozen=True)
class SamplingConfig:
    num_steps: int = 20  # K: Euler steps over the whole of [0, 1]
    cfg_scale: float = 5.0  # w in v_null + w (v_high - v_null); 1 = conditional only
    num_proposals: int = 60  # N per scene
    s_min: float = 0.9  # target PDM score in r_high ~ U(s_min, s_max)
    s_max: float = 1.0
    t_min: float = 0.5  # t_init ~ U(t_min, t_max); 0 = pure noise, 1 = the anchor itself
    t_max: float = 0.9
    # r_high (paper, "Reward Subset for Classifier-Free Guidance"): the rewards the conditional branch asks
    # for, each its spec's target; every other reward of the variant is null. conf: the variant's `guided`
    # list; a name the variant lacks, or one without a target, is refused.
    guided_rewards: tuple[str, ...] = ("nc", "hc", "pdm_score", "ttc_time", "ego_area")
    # The selector's aggregation weights w_k of EP, TTC, HC (Table 9): they rank proposals, so they are an
    # inference knob beside the sampling ones, not part of the trained model.
    score_weights: dict[str, float] = field(default_factory=lambda: {"ep": 1.0, "ttc": 1.0, "hc": 1.0})

    def __post_init__(self):
        if self.num_steps < 1:
            raise ValueError(f"sampling.num_steps={self.num_steps} must be >= 1")
        if self.num_proposals < 1:
            raise ValueError(f"sampling.num_proposals={self.num_proposals} must be >= 1")
        if not self.cfg_scale >= 0.0:  # also NaN
            raise ValueError(f"sampling.cfg_scale={self.cfg_scale} must be >= 0 (0: the null branch alone)")
        if not 0.0 <= self.t_min <= self.t_max <= 1.0:
            raise ValueError(
                f"sampling.t_min={self.t_min}, sampling.t_max={self.t_max}: need 0 <= t_min <= t_max <= 1"
            )
        check_weights(self.score_weights)
        if not 0.0 <= self.s_min <= self.s_max <= 1.0:
            raise ValueError(
                f"sampling.s_min={self.s_min}, sampling.s_max={self.s_max}: need 0 <= s_min <= s_max <= 1"
            )

    def draw_controls(
        self, batch_size: int, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Per-proposal target PDM score and t_init, each (B, N), uniform in their ranges."""
        shape = (batch_size, self.num_proposals)
        u_score, u_time = torch.rand((2, *shape), generator=generator)
        target_score = self.s_min + (self.s_max - self.s_min) * u_score
        t_init = self.t_min + (self.t_max - self.t_min) * u_time
        return target_score, t_init
