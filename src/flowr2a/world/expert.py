"""The "human" expert: an IDM driver on its route that changes lanes around blockages and, now and
then, breaks a rule (speeding, running a light, wandering in its lane, tailgating)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.world.agents import Agent, Driver
from flowr2a.world.config import ExpertConfig, RoadUserConfig


def sample_expert(
    cfg: ExpertConfig, users: RoadUserConfig, limit: float, rng: np.random.Generator
) -> tuple[Driver, dict]:
    """A driver plus the list of rule deviations it was given (kept in the log for statistics)."""
    deviations = {
        "speeding": rng.random() < cfg.speeding_probability,
        "runs_lights": rng.random() < cfg.run_light_probability,
        "wanders": rng.random() < cfg.wander_probability,
        "tailgates": rng.random() < cfg.tailgate_probability,
    }
    speed = limit * (
        rng.uniform(*cfg.speeding_factor) if deviations["speeding"] else rng.uniform(*cfg.speed_factor)
    )
    driver = Driver(
        desired_speed=speed,
        headway=users.tailgate_headway if deviations["tailgates"] else rng.uniform(*cfg.headway),
        max_accel=rng.uniform(*cfg.max_accel),
        comfort_decel=rng.uniform(*cfg.comfort_decel),
        min_gap=users.tailgate_min_gap if deviations["tailgates"] else users.ego_min_gap,
        max_decel=users.ego_max_decel,
        ignores_lights=deviations["runs_lights"],
        max_lateral_accel=rng.uniform(*cfg.max_lateral_accel)
        * (users.speeding_lateral_accel_factor if deviations["speeding"] else 1.0),
    )
    return driver, deviations


def smoothstep(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass
class EgoBehaviour:
    """Lateral control of the ego on its path: lane changes (offsets to neighbouring lanes) and wander."""

    lane_offsets: list[float]  # lateral offsets of the lanes it may move to (0 = its own lane)
    trigger_distance: float
    change_duration: float
    wander_length: float  # m per wander cycle
    wander_amplitude: float = 0.0
    wander_phase: float = 0.0
    base: float = 0.0
    change_start: float | None = None
    change_from: float = 0.0
    change_to: float = 0.0

    def settle(self, ego: Agent) -> None:
        """Start the ego where its lateral law puts it, so the first step has no sideways jump."""
        ego.lateral = self.base + self.wander_amplitude * np.sin(
            2 * np.pi * ego.s / self.wander_length + self.wander_phase
        )

    def update_lateral(
        self, ego: Agent, agents: list[Agent], boxes: np.ndarray, time: float, dt: float
    ) -> None:
        if self.change_start is None and len(self.lane_offsets) > 1 and ego.speed > 1.0:
            self._maybe_start_change(ego, agents, boxes, time)
        if self.change_start is not None:
            u = (time - self.change_start) / self.change_duration
            self.base = self.change_from + (self.change_to - self.change_from) * smoothstep(u)
            if u >= 1.0:
                self.change_start = None
        # Wander over distance, not time, so that a stopped ego does not drift sideways.
        wander = self.wander_amplitude * np.sin(2 * np.pi * ego.s / self.wander_length + self.wander_phase)
        previous = ego.lateral
        ego.lateral = self.base + wander
        travelled = ego.speed * dt
        if travelled > 1e-3:
            ego.heading_offset = float(np.arctan2(ego.lateral - previous, travelled))

    def _maybe_start_change(self, ego: Agent, agents: list[Agent], boxes: np.ndarray, time: float) -> None:
        others = [j for j, a in enumerate(agents) if a is not ego]
        s_p, d_p = ego.path.project(boxes[others, :2])
        speeds = np.hypot(boxes[others, 3], boxes[others, 4])
        ahead = s_p - ego.s
        in_lane = np.abs(d_p - self.base) < 1.8
        slow = speeds < 0.5 * ego.driver.desired_speed
        blocked = in_lane & slow & (ahead > 0) & (ahead < self.trigger_distance)
        if not blocked.any():
            return
        for target in sorted(self.lane_offsets, key=lambda o: abs(o - self.base)):
            if target == self.base:
                continue
            near = (np.abs(d_p - target) < 2.0) & (ahead > -15.0) & (ahead < self.trigger_distance + 10.0)
            if not near.any():
                self.change_start, self.change_from, self.change_to = time, self.base, target
                return
