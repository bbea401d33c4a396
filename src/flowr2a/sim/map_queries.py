"""Per-step map flags of the ego (docs/scoring.md §2.4) from an exact grid index of the scene map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.sim.map_index import MapIndex
from flowr2a.world.road_map import DRIVABLE_LAYERS, LANE_LAYERS, MapLayer, RoadMap

SCORED_LAYERS = (*LANE_LAYERS, *DRIVABLE_LAYERS)


def _mask(positions: np.ndarray, words: int) -> np.ndarray:
    mask = np.zeros(words, dtype=np.uint64)
    for p in positions:
        mask[p // 64] |= np.uint64(1) << np.uint64(p % 64)
    return mask


def _any(bits: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return ((bits & mask) != 0).any(axis=-1)


def _more_than_one(bits: np.ndarray) -> np.ndarray:
    """More than one bit set across the last (word) axis."""
    within = ((bits & (bits - np.uint64(1))) != 0).any(axis=-1)
    return within | ((bits != 0).sum(axis=-1) > 1)


@dataclass
class SceneMap:
    index: MapIndex
    map_polygon: np.ndarray  # (Q,) RoadMap index of each indexed polygon
    lanes: np.ndarray  # (W,) bit masks over the indexed polygons
    route_lanes: np.ndarray
    drivable: np.ndarray
    intersection: np.ndarray

    @classmethod
    def build(cls, road_map: RoadMap, lo: np.ndarray, hi: np.ndarray, cell: float) -> SceneMap:
        """The scored layers of `road_map` indexed over the box [lo, hi] (see MapIndex)."""
        layers = road_map.polygon_layers
        chosen = np.flatnonzero(np.isin(layers, [int(x) for x in SCORED_LAYERS]))
        if not np.isin(layers[chosen], [int(x) for x in DRIVABLE_LAYERS]).any():
            raise ValueError(
                "the scene map has no drivable area (no ROADBLOCK, INTERSECTION or CARPARK_AREA polygon)"
            )
        index = MapIndex.build([road_map.polygon(i) for i in chosen], lo, hi, cell)
        words = index.words
        layer_of = layers[chosen]
        on_route = road_map.polygon_on_route[chosen]
        is_lane = np.isin(layer_of, [int(x) for x in LANE_LAYERS])
        return cls(
            index=index,
            map_polygon=chosen,
            lanes=_mask(np.flatnonzero(is_lane), words),
            route_lanes=_mask(np.flatnonzero(is_lane & on_route), words),
            drivable=_mask(np.flatnonzero(np.isin(layer_of, [int(x) for x in DRIVABLE_LAYERS])), words),
            intersection=_mask(np.flatnonzero(layer_of == MapLayer.INTERSECTION), words),
        )

    def bits_of_polygon(self, bits: np.ndarray, map_index: int) -> np.ndarray:
        """Whether each point's bit set contains RoadMap polygon `map_index`."""
        position = int(np.flatnonzero(self.map_polygon == map_index)[0])
        return (bits[..., position // 64] >> np.uint64(position % 64)) & np.uint64(1) != 0


@dataclass
class EgoAreas:
    multiple_lanes: np.ndarray  # (N, T) bool
    non_drivable: np.ndarray
    oncoming: np.ndarray  # centre on no on-route lane
    centre_in_intersection: np.ndarray
    rear_in_intersection: np.ndarray
    corner_bits: np.ndarray  # (N, T, 4, W)


def ego_areas(scene_map: SceneMap, points: np.ndarray) -> EgoAreas:
    """points (N, T, 6, 2): the four corners FL, RL, RR, FR, the centre and the rear axle -> per-step flags."""
    n, t = points.shape[:2]
    bits = scene_map.index.query(points.reshape(-1, 2)).reshape(n, t, 6, -1)
    corner_bits, centre_bits, rear_bits = bits[:, :, :4], bits[:, :, 4], bits[:, :, 5]
    lane_bits = corner_bits & scene_map.lanes
    touched = np.bitwise_or.reduce(lane_bits, axis=2)  # lanes holding at least one corner
    common = np.bitwise_and.reduce(lane_bits, axis=2)  # lanes holding all four corners
    return EgoAreas(
        multiple_lanes=_more_than_one(touched) & ~(common != 0).any(-1),
        non_drivable=~_any(corner_bits, scene_map.drivable).all(axis=2),
        oncoming=~_any(centre_bits, scene_map.route_lanes),
        centre_in_intersection=_any(centre_bits, scene_map.intersection),
        rear_in_intersection=_any(rear_bits, scene_map.intersection),
        corner_bits=corner_bits,
    )
