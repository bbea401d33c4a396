"""TLC: the ego polygon must not touch an on-route lane connector while its light is red (§3.4)."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.map_index import _segments_cross
from flowr2a.sim.map_queries import EgoAreas, SceneMap
from flowr2a.world.scene import Scene


def red_light_violations(
    scene: Scene, scene_map: SceneMap, corners: np.ndarray, areas: EgoAreas
) -> np.ndarray:
    """corners (N, T, 4, 2) -> (N, T) bool: the ego touches a red on-route connector at that step."""
    n, t_count = corners.shape[:2]
    road_map = scene.road_map
    red = scene.red_lights[:t_count] & road_map.polygon_on_route[None]  # (T, M)
    touching = np.zeros((n, t_count), dtype=bool)
    box_centre = corners.mean(axis=2)  # (N, T, 2)
    box_radius = np.linalg.norm(corners[:, :, 0] - box_centre, axis=-1)
    for m in np.flatnonzero(red.any(0)):
        ring = road_map.polygon(m)
        steps = np.flatnonzero(red[:, m])
        centre = 0.5 * (ring.min(0) + ring.max(0))
        radius = 0.5 * np.linalg.norm(ring.max(0) - ring.min(0))
        near = np.linalg.norm(box_centre[:, steps] - centre, axis=-1) <= box_radius[:, steps] + radius
        traj, s = np.nonzero(near)
        if not len(traj):
            continue
        st = steps[s]
        corner_in = scene_map.bits_of_polygon(areas.corner_bits[traj, st], m).any(axis=-1)
        box = corners[traj, st]  # (C, 4, 2)
        hit = corner_in | _vertex_in_box(ring, box) | _edges_cross(ring, box)
        touching[traj[hit], st[hit]] = True
    return touching


def _vertex_in_box(ring: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(C,) any ring vertex inside or on the closed rectangle box (C, 4, 2) [FL, RL, RR, FR]."""
    origin = box[:, 1]  # RL
    along = box[:, 0] - box[:, 1]  # RL -> FL
    across = box[:, 2] - box[:, 1]  # RL -> RR
    rel = ring[None] - origin[:, None]  # (C, V, 2)
    a = (rel * along[:, None]).sum(-1) / (along**2).sum(-1)[:, None]
    b = (rel * across[:, None]).sum(-1) / (across**2).sum(-1)[:, None]
    return ((a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)).any(axis=1)


def _edges_cross(ring: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(C,) any box edge properly crosses any ring edge."""
    ring_a, ring_b = ring, np.roll(ring, -1, axis=0)
    out = np.zeros(len(box), dtype=bool)
    for i in range(4):
        p, q = box[:, i], box[:, (i + 1) % 4]
        c, v = len(box), len(ring)
        crosses = _segments_cross(
            np.repeat(p, v, 0), np.repeat(q, v, 0), np.tile(ring_a, (c, 1)), np.tile(ring_b, (c, 1))
        )
        out |= crosses.reshape(c, v).any(axis=1)
    return out
