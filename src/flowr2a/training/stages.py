"""The two training stages of FlowR2A (paper App. "Training"), as one Lightning fit over consecutive epochs.

Stage 1 (epochs [0, stage1_epochs)) trains everything jointly. Stage 2 (the next stage2_epochs) freezes all
but the mode selector and trains it on the decoder's own proposals, labeled online, mixed with
`stage2_vocab_draws` vocabulary trajectories drawn by inverse density. One fit (not two) keeps a single
checkpoint lineage: resuming from any checkpoint lands in the right stage by its epoch.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StagesConfig:
    stage1_epochs: int = 8
    stage2_epochs: int = 1  # 0: no stage 2 (the selector keeps its stage-1 training on vocabulary draws)
    stage2_vocab_draws: int = 32  # vocabulary trajectories per scene beside the proposals
    stage2_lr: float = 3e-4  # peak LR of stage 2's own warm-up + cosine schedule
    stage2_scene_fraction: float = 0.4  # share of the scenes a stage-2 epoch labels online (its cost)

    def __post_init__(self):
        if self.stage1_epochs < 1 or self.stage2_epochs < 0:
            raise ValueError(
                f"stages.stage1_epochs={self.stage1_epochs} must be >= 1 and "
                f"stages.stage2_epochs={self.stage2_epochs} >= 0"
            )
        if not 0 < self.stage2_scene_fraction <= 1:
            raise ValueError(f"stages.stage2_scene_fraction={self.stage2_scene_fraction} must be in (0, 1]")
        if self.stage2_vocab_draws < 0 or self.stage2_lr <= 0:
            raise ValueError(
                f"stages.stage2_vocab_draws={self.stage2_vocab_draws} must be >= 0 and "
                f"stages.stage2_lr={self.stage2_lr} > 0"
            )

    @property
    def total_epochs(self) -> int:
        return self.stage1_epochs + self.stage2_epochs

    def stage_of(self, epoch: int) -> int:
        return 1 if epoch < self.stage1_epochs else 2
