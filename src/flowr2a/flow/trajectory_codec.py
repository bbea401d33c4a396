"""Trajectory representation for the flow model (docs/method.md §4, paper App. "Trajectory Representation").

A trajectory is 8 ego-frame poses (x, y, heading) at 0.5 s. The flow model sees 4 dims per pose:
(x_n, y_n, sin h, cos h), with x_n = range * (2 (x + x_offset) / x_span - 1), i.e. for range 2
x_n = 4 (x + 1.2) / 56.9 - 2, which maps x in [-1.2, 55.7] m and y in [-20, 26] m onto [-2, 2]. The noise is
standard normal, so the data spans about +-2 noise standard deviations.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class TrajectoryCodec:
    x_offset: float = 1.2  # m; x = -x_offset maps to -range
    x_span: float = 56.9  # m; covered x extent
    y_offset: float = 20.0  # m
    y_span: float = 46.0  # m
    range: float = 2.0  # normalised coordinates lie in [-range, range]

    def __post_init__(self):
        for name in ("x_span", "y_span", "range"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"codec.{name}={value} must be > 0")

    def encode(self, poses: Tensor) -> Tensor:
        """(..., 8, 3) metres and radians -> (..., 8, 4) (x_n, y_n, sin h, cos h)."""
        x, y, heading = poses.unbind(-1)  # each (..., 8)
        x_n = 2 * self.range * (x + self.x_offset) / self.x_span - self.range
        y_n = 2 * self.range * (y + self.y_offset) / self.y_span - self.range
        return torch.stack([x_n, y_n, torch.sin(heading), torch.cos(heading)], dim=-1)  # (..., 8, 4)

    def decode(self, actions: Tensor) -> Tensor:
        """(..., 8, 4) -> (..., 8, 3). atan2 ignores the length of (sin, cos), which CFG does not preserve."""
        x_n, y_n, sin_h, cos_h = actions.unbind(-1)  # each (..., 8)
        x = (x_n + self.range) * self.x_span / (2 * self.range) - self.x_offset
        y = (y_n + self.range) * self.y_span / (2 * self.range) - self.y_offset
        return torch.stack([x, y, torch.atan2(sin_h, cos_h)], dim=-1)  # (..., 8, 3)
