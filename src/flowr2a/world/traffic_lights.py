"""Signal phases of a junction: two groups alternate green -> yellow -> all-red, sampled at 2 Hz as NAVSIM.

Only red is "red" for TLC; yellow is not (NAVSIM stores lights as is_red flags).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.world.config import LightConfig

GREEN, YELLOW, RED = 0, 1, 2


@dataclass(frozen=True)
class SignalPlan:
    green: float
    yellow: float
    all_red: float
    offset: float  # s into the cycle at log time 0

    @property
    def cycle(self) -> float:
        return 2.0 * (self.green + self.yellow + self.all_red)

    def state(self, group: int, time: np.ndarray) -> np.ndarray:
        """GREEN / YELLOW / RED of `group` (0 or 1) at log times (held at 2 Hz samples)."""
        held = np.floor(np.asarray(time) * 2.0 + 1e-9) / 2.0
        phase = (held + self.offset + group * 0.5 * self.cycle) % self.cycle
        state = np.full(phase.shape, RED)
        state[phase < self.green + self.yellow] = YELLOW
        state[phase < self.green] = GREEN
        return state


def sample_plan(cfg: LightConfig, rng: np.random.Generator) -> SignalPlan:
    plan = SignalPlan(rng.uniform(*cfg.green), cfg.yellow, cfg.all_red, 0.0)
    return SignalPlan(plan.green, plan.yellow, plan.all_red, rng.uniform(0.0, plan.cycle))
