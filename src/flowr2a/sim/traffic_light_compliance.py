"""TLC: the ego polygon must not touch an on-route lane connector while its light is red (§3.4)."""

from __future__ import annotations

import numpy as np

from flowr2a.sim.geometry import rectangles_intersect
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
    # The mean of the four corners, summed in order (a mean over an axis of length 4 is slow in numpy).
    box_centre = (corners[:, :, 0] + corners[:, :, 1] + corners[:, :, 2] + corners[:, :, 3]) / 4  # (N, T, 2)
    offset = corners[:, :, 0] - box_centre
    box_radius = np.sqrt(offset[..., 0] ** 2 + offset[..., 1] ** 2)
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
        inside = scene_map.bits_of_polygon(areas.corner_bits[traj, st], m).any(axis=-1)
        touching[traj[inside], st[inside]] = True
        rest = np.flatnonzero(~inside)
        hit = _boundary_touches_box(ring, corners[traj[rest], st[rest]])
        touching[traj[rest[hit]], st[rest[hit]]] = True
    return touching


def _boundary_touches_box(ring: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(C,) whether any ring edge touches the closed rectangle box (C, 4, 2) [FL, RL, RR, FR].

    With no box corner inside the ring, the two shapes meet exactly when some edge meets the box. A box
    can only meet an edge whose nearest vertex lies within (box circumradius + longest edge / 2) of the
    box centre, which leaves few (box, edge) pairs for the exact separating-axis test.
    """
    a, b = ring, np.roll(ring, -1, axis=0)
    mid, half = 0.5 * (a + b), 0.5 * np.linalg.norm(b - a, axis=1)
    heading = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
    centre = box.mean(axis=1)  # (C, 2)
    radius = np.linalg.norm(box[:, 0] - centre, axis=-1)
    gap2 = (centre[:, None, 0] - mid[None, :, 0]) ** 2 + (centre[:, None, 1] - mid[None, :, 1]) ** 2  # (C, V)
    pair_box, pair_edge = np.nonzero(gap2 <= (radius[:, None] + half[None]) ** 2)
    if not len(pair_box):
        return np.zeros(len(box), dtype=bool)
    forward = box[pair_box, 0] - box[pair_box, 1]  # RL -> FL
    side = box[pair_box, 0] - box[pair_box, 3]  # FR -> FL
    extent = np.stack([0.5 * np.linalg.norm(forward, axis=-1), 0.5 * np.linalg.norm(side, axis=-1)], -1)
    meets = rectangles_intersect(
        centre[pair_box],
        np.arctan2(forward[:, 1], forward[:, 0]),
        extent,
        mid[pair_edge],
        heading[pair_edge],
        np.stack([half[pair_edge], np.zeros(len(pair_edge))], -1),
    )
    out = np.zeros(len(box), dtype=bool)
    out[pair_box[meets]] = True
    return out
