"""The drivable map of one scene: typed polygons, lane centerlines and the route centerline.

Polygons follow NAVSIM's PDM drivable map (docs/scoring.md §2.2): LANE and LANE_CONNECTOR polygons for
the interior lanes, ROADBLOCK polygons for groups of same-direction lanes, INTERSECTION polygons, and
CARPARK_AREA. Roadblock connectors are not polygons of their own, as in NAVSIM: inside a junction the
drivable area is the INTERSECTION polygon.

Ragged rings are stored flat (`vertices` plus `offsets`) so that a map serialises as plain arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class MapLayer(IntEnum):
    LANE = 0
    LANE_CONNECTOR = 1
    ROADBLOCK = 2
    INTERSECTION = 3
    CARPARK_AREA = 4
    CROSSWALK = 5  # not drivable by itself; used by pedestrians and drawn in the BEV


LANE_LAYERS = (MapLayer.LANE, MapLayer.LANE_CONNECTOR)
DRIVABLE_LAYERS = (MapLayer.ROADBLOCK, MapLayer.INTERSECTION, MapLayer.CARPARK_AREA)


def pack_ragged(arrays: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack (n_i, 2) arrays into one (sum n_i, 2) array and (len+1,) offsets."""
    lengths = [len(a) for a in arrays]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    flat = np.concatenate(arrays, axis=0) if arrays else np.zeros((0, 2))
    return flat.astype(np.float64).reshape(-1, 2), offsets


@dataclass(frozen=True)
class RoadMap:
    polygon_ids: tuple[str, ...]  # (M,)
    polygon_layers: np.ndarray  # (M,) int8, MapLayer
    polygon_on_route: np.ndarray  # (M,) bool: lane or connector of a route roadblock
    polygon_vertices: np.ndarray  # (sum n_i, 2) float64, global frame, open rings (first != last)
    polygon_offsets: np.ndarray  # (M + 1,) int64
    centerline_vertices: np.ndarray  # (sum k_i, 2) lane centerlines in driving direction; empty for non-lanes
    centerline_offsets: np.ndarray  # (M + 1,) int64
    speed_limits: np.ndarray  # (M,) float64 m/s (lanes and connectors; 0 elsewhere)
    route_centerline: np.ndarray  # (K, 2) the PDM-style route centerline used by EP and LK

    def __post_init__(self):
        m = len(self.polygon_ids)
        for name in ("polygon_layers", "polygon_on_route", "speed_limits"):
            if len(getattr(self, name)) != m:
                raise ValueError(f"RoadMap.{name} has length {len(getattr(self, name))}, expected {m}")
        if len(self.polygon_offsets) != m + 1 or len(self.centerline_offsets) != m + 1:
            raise ValueError("RoadMap offsets must have one entry per polygon plus one")

    @property
    def num_polygons(self) -> int:
        return len(self.polygon_ids)

    def polygon(self, index: int) -> np.ndarray:
        """(n, 2) open ring of polygon `index`."""
        return self.polygon_vertices[self.polygon_offsets[index] : self.polygon_offsets[index + 1]]

    def centerline(self, index: int) -> np.ndarray:
        """(k, 2) centerline of lane or connector `index` (empty for other layers)."""
        return self.centerline_vertices[self.centerline_offsets[index] : self.centerline_offsets[index + 1]]

    def indices(self, *layers: MapLayer, on_route: bool | None = None) -> np.ndarray:
        mask = np.isin(self.polygon_layers, [int(layer) for layer in layers])
        if on_route is not None:
            mask &= self.polygon_on_route == on_route
        return np.flatnonzero(mask)

    def index_of(self, polygon_id: str) -> int:
        return self.polygon_ids.index(polygon_id)
