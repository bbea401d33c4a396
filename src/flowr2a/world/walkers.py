"""Pedestrians walking a straight line from `start` to `end`, all of a log's at once.

Their lines never change, so `WalkerLines` holds them (built once per log) and each step reads only how
far each has walked. The floats are those of the one walker at a time formulation that
tests/test_world.py keeps as the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.world.agents import Agent


@dataclass(frozen=True)
class WalkerLines:
    index: np.ndarray  # (W,) position of each walker in the log's agent list
    start: np.ndarray  # (W, 2)
    unit: np.ndarray  # (W, 2) unit vector from start to end
    length: np.ndarray  # (W,) m from start to end
    heading: np.ndarray  # (W,) of unit
    walk_speed: np.ndarray  # (W,) m/s
    walk_time: np.ndarray  # (W,) log time at which each sets off
    half_width: np.ndarray  # (W,) half the walker's box width

    @classmethod
    def of(cls, agents: list[Agent]) -> WalkerLines:
        index = np.array([n for n, agent in enumerate(agents) if agent.kind == "walker"], dtype=int)
        walkers = [agents[n] for n in index]
        length = np.array([float(np.linalg.norm(w.end - w.start)) for w in walkers])
        unit = np.array([(w.end - w.start) / d for w, d in zip(walkers, length)]).reshape(-1, 2)
        return cls(
            index=index,
            start=np.array([w.start for w in walkers], dtype=float).reshape(-1, 2),
            unit=unit,
            length=length,
            heading=np.arctan2(unit[:, 1], unit[:, 0]),
            walk_speed=np.array([w.walk_speed for w in walkers], dtype=float),
            walk_time=np.array([w.walk_time for w in walkers], dtype=float),
            half_width=np.array([0.5 * w.size[1] for w in walkers]),
        )

    def __len__(self) -> int:
        return len(self.index)


def walker_boxes(lines: WalkerLines, agents: list[Agent]) -> np.ndarray:
    """(W, 5) box-centre x, y, heading, vx, vy of every walker now."""
    walked = np.array([agents[n].walked for n in lines.index], dtype=float)
    walking = np.array([agents[n].walking for n in lines.index], dtype=bool)
    xy = lines.start + walked[:, None] * lines.unit  # (W, 2)
    v = lines.unit * lines.walk_speed[:, None] * walking[:, None]
    return np.concatenate([xy, lines.heading[:, None], v], axis=1)


def step_walkers(
    lines: WalkerLines,
    agents: list[Agent],
    vehicle_boxes: np.ndarray,
    vehicle_sizes: np.ndarray,
    time: float,
    dt: float,
    clearance: float,
) -> None:
    """Walk each walker on along its line unless its next position is within `clearance` of a vehicle's
    box (V, 5) of size (V, 3); a walker waits before it sets off and stops at the end of its line."""
    walkers = [agents[n] for n in lines.index]
    walked = np.array([w.walked for w in walkers], dtype=float)  # (W,)
    on_way = (time >= lines.walk_time) & (walked < lines.length)
    next_walked = np.minimum(lines.length, walked + lines.walk_speed * dt)
    ahead = lines.start + next_walked[:, None] * lines.unit  # (W, 2)
    dx = ahead[:, 0, None] - vehicle_boxes[None, :, 0]  # (W, V)
    dy = ahead[:, 1, None] - vehicle_boxes[None, :, 1]
    cos_h, sin_h = np.cos(vehicle_boxes[:, 2]), np.sin(vehicle_boxes[:, 2])
    along = np.abs(dx * cos_h + dy * sin_h)
    across = np.abs(-dx * sin_h + dy * cos_h)
    margin = (clearance + lines.half_width)[:, None]
    in_way = (along <= 0.5 * vehicle_sizes[:, 0] + margin) & (across <= 0.5 * vehicle_sizes[:, 1] + margin)
    walking = on_way & ~in_way.any(1)  # else wait for the vehicle
    for walker, moves, distance in zip(walkers, walking, next_walked):
        walker.walking = bool(moves)
        if moves:
            walker.walked = float(distance)
