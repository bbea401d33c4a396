"""Procedural road layouts: straight and curved roads, 4-way and T junctions, with a lane graph.

Right-hand traffic. A road is a divider polyline; its forward lanes lie to the right of the divider in
its direction, its oncoming lanes to the left, driven the other way. Lanes of one direction form a
ROADBLOCK. Inside a junction, LANE_CONNECTORs join inbound lanes to outbound lanes; the INTERSECTION
polygon is the drivable area there (NAVSIM adds no roadblock-connector polygons).
Lanes in a roadblock are ordered from the divider outwards: index 0 is the leftmost lane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.spatial import ConvexHull

from flowr2a.world.config import MapConfig
from flowr2a.world.geometry import arclength, bezier, offset_polyline, resample, rotation, strip_polygon
from flowr2a.world.road_map import MapLayer, RoadMap, pack_ragged


@dataclass
class Lane:
    id: str
    layer: MapLayer
    centerline: np.ndarray  # (n, 2), in driving direction
    width: float
    roadblock: str
    speed_limit: float
    successors: list[str] = field(default_factory=list)
    turn: str | None = None  # connectors: "left" | "straight" | "right"
    light_group: int | None = None  # connectors of a signalised junction
    polygon: np.ndarray | None = None

    @property
    def length(self) -> float:
        """Arclength of the centerline [m]."""
        return float(arclength(self.centerline)[-1])

    def __post_init__(self):
        if self.polygon is None:
            half = 0.5 * self.width
            self.polygon = strip_polygon(
                offset_polyline(self.centerline, half), offset_polyline(self.centerline, -half)
            )


@dataclass
class Crossing:
    """A line pedestrians walk along to cross the road (crosswalk or mid-block)."""

    start: np.ndarray
    end: np.ndarray


@dataclass
class MapLayout:
    scene_type: str
    lanes: dict[str, Lane]
    roadblocks: dict[str, list[str]]  # roadblock id -> lane ids, leftmost first
    roadblock_polygons: dict[str, np.ndarray]
    intersections: list[np.ndarray]
    crosswalks: list[np.ndarray]
    crossings: list[Crossing]
    num_light_groups: int  # 0: unsignalised
    stop_setback: float  # m before a signalised connector where drivers stop (clear of the crosswalk)
    route_options: list[tuple[list[str], str]]  # (route roadblocks, ego roadblock) an ego may follow

    def transform(self, angle: float, shift: np.ndarray) -> MapLayout:
        """Rigidly move the whole layout (global frames are arbitrary; this catches frame bugs)."""
        rot = rotation(angle)

        def move(points):
            return points @ rot.T + shift

        for lane in self.lanes.values():
            lane.centerline, lane.polygon = move(lane.centerline), move(lane.polygon)
        self.roadblock_polygons = {k: move(v) for k, v in self.roadblock_polygons.items()}
        self.intersections = [move(p) for p in self.intersections]
        self.crosswalks = [move(p) for p in self.crosswalks]
        self.crossings = [Crossing(move(c.start[None])[0], move(c.end[None])[0]) for c in self.crossings]
        return self

    def to_road_map(self, route_roadblocks: list[str], route_centerline: np.ndarray) -> RoadMap:
        ids, layers, on_route, rings, centerlines, limits = [], [], [], [], [], []
        route = set(route_roadblocks)
        for lane in self.lanes.values():
            ids.append(lane.id)
            layers.append(lane.layer)
            on_route.append(lane.roadblock in route)
            rings.append(lane.polygon)
            centerlines.append(lane.centerline)
            limits.append(lane.speed_limit)
        extra = [(rb, MapLayer.ROADBLOCK, ring) for rb, ring in self.roadblock_polygons.items()]
        extra += [
            (f"intersection_{i}", MapLayer.INTERSECTION, ring) for i, ring in enumerate(self.intersections)
        ]
        extra += [(f"crosswalk_{i}", MapLayer.CROSSWALK, ring) for i, ring in enumerate(self.crosswalks)]
        for name, layer, ring in extra:
            ids.append(name)
            layers.append(layer)
            on_route.append(False)
            rings.append(ring)
            centerlines.append(np.zeros((0, 2)))
            limits.append(0.0)
        vertices, offsets = pack_ragged(rings)
        cl_vertices, cl_offsets = pack_ragged(centerlines)
        return RoadMap(
            polygon_ids=tuple(ids),
            polygon_layers=np.asarray(layers, dtype=np.int8),
            polygon_on_route=np.asarray(on_route, dtype=bool),
            polygon_vertices=vertices,
            polygon_offsets=offsets,
            centerline_vertices=cl_vertices,
            centerline_offsets=cl_offsets,
            speed_limits=np.asarray(limits, dtype=np.float64),
            route_centerline=np.asarray(route_centerline, dtype=np.float64),
        )


# ------------------------------------------------------------------------------------------------ roads
def _directional_lanes(
    divider: np.ndarray, count: int, width: float, side: int, prefix: str, limit: float
) -> tuple[list[Lane], np.ndarray]:
    """Lanes on one side of a divider (side -1: right, driven along it; +1: left, driven against it)."""
    lanes = []
    for i in range(count):
        centre = offset_polyline(divider, side * (i + 0.5) * width)
        if side > 0:
            centre = centre[::-1]
        lanes.append(Lane(f"{prefix}_{i}", MapLayer.LANE, centre, width, prefix, limit))
    inner = divider if side < 0 else divider[::-1]
    outer = offset_polyline(divider, side * count * width)
    outer = outer if side < 0 else outer[::-1]
    left, right = (inner, outer)  # in driving direction the divider is on the left
    return lanes, strip_polygon(left, right)


def _road_divider(cfg: MapConfig, rng: np.random.Generator, curved: bool) -> np.ndarray:
    if not curved:
        return resample(np.array([[-100.0, 0.0], [cfg.road_length - 100.0, 0.0]]), 1.0)
    radius = rng.uniform(*cfg.curve_radius)
    angle = np.deg2rad(rng.uniform(*cfg.curve_angle_deg)) * rng.choice([-1.0, 1.0])
    lead_in = rng.uniform(*cfg.curve_lead_in)
    theta = np.linspace(0.0, angle, max(8, int(abs(angle) * radius)))
    arc = np.stack([radius * np.sin(np.abs(theta)), np.sign(angle) * radius * (1 - np.cos(theta))], axis=1)
    arc[:, 0] += lead_in
    exit_dir = np.array([np.cos(angle), np.sin(angle)])
    tail = arc[-1] + np.linspace(1.0, cfg.road_length - lead_in - radius * abs(angle), 40)[:, None] * exit_dir
    head = np.array([[-100.0, 0.0], [lead_in, 0.0]])
    return resample(np.concatenate([head, arc[1:], tail]), 1.0)


def build_road(cfg: MapConfig, rng: np.random.Generator, curved: bool) -> MapLayout:
    width = rng.uniform(*cfg.lane_width)
    limit = rng.uniform(*cfg.speed_limit)
    divider = _road_divider(cfg, rng, curved)
    n_fwd = int(rng.integers(cfg.forward_lanes[0], cfg.forward_lanes[1] + 1))
    n_back = int(rng.integers(cfg.oncoming_lanes[0], cfg.oncoming_lanes[1] + 1))
    fwd, fwd_poly = _directional_lanes(divider, n_fwd, width, -1, "road_fwd", limit)
    back, back_poly = _directional_lanes(divider, n_back, width, +1, "road_back", limit)
    lanes = {lane.id: lane for lane in fwd + back}
    crossings = []
    for _ in range(2):  # mid-block crossing lines for jaywalkers
        s = rng.uniform(*cfg.crossing_position)
        i = int(np.clip(s + 100.0, 0, len(divider) - 2))
        tangent = divider[i + 1] - divider[i]
        normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
        crossings.append(
            Crossing(
                divider[i] - normal * (n_fwd * width + cfg.sidewalk_offset),
                divider[i] + normal * (n_back * width + cfg.sidewalk_offset),
            )
        )
    return MapLayout(
        scene_type="curve" if curved else "straight",
        lanes=lanes,
        roadblocks={"road_fwd": [lane.id for lane in fwd], "road_back": [lane.id for lane in back]},
        roadblock_polygons={"road_fwd": fwd_poly, "road_back": back_poly},
        intersections=[],
        crosswalks=[],
        crossings=crossings,
        num_light_groups=0,
        stop_setback=0.0,
        route_options=[(["road_fwd"], "road_fwd")],
    )


# -------------------------------------------------------------------------------------------- junctions
def _turn_of(angle_in: float, angle_out: float) -> str:
    rel = (angle_out - (angle_in + np.pi) + np.pi) % (2 * np.pi) - np.pi
    if abs(rel) < np.deg2rad(30):
        return "straight"
    return "left" if rel > 0 else "right"


def build_junction(cfg: MapConfig, rng: np.random.Generator, num_arms: int) -> MapLayout:
    width = rng.uniform(*cfg.lane_width)
    limit = rng.uniform(*cfg.speed_limit)
    angles = (
        np.deg2rad([0.0, 90.0, 180.0, 270.0][:num_arms]) if num_arms == 4 else np.deg2rad([0.0, 90.0, 180.0])
    )
    counts = [
        (
            int(rng.integers(cfg.forward_lanes[0], cfg.forward_lanes[1] + 1)),
            int(rng.integers(cfg.oncoming_lanes[0], cfg.oncoming_lanes[1] + 1)),
        )
        for _ in angles
    ]
    # Arms facing each other share lane counts, so straight connectors line up.
    if num_arms >= 3:
        counts[2] = (counts[0][1], counts[0][0])
    if num_arms == 4:
        counts[3] = (counts[1][1], counts[1][0])
    half_widths = [max(n_in, n_out) * width for n_in, n_out in counts]
    radius = max(half_widths) + cfg.junction_margin
    lanes, roadblocks, polygons, crosswalks, crossings, edge_corners = {}, {}, {}, [], [], []
    inbound, outbound = {}, {}
    for a, (theta, (n_in, n_out)) in enumerate(zip(angles, counts)):
        u = np.array([np.cos(theta), np.sin(theta)])
        divider = resample(np.stack([radius * u, (radius + cfg.arm_length) * u]), 1.0)
        out_lanes, out_poly = _directional_lanes(divider, n_out, width, -1, f"arm{a}_out", limit)
        in_lanes, in_poly = _directional_lanes(divider, n_in, width, +1, f"arm{a}_in", limit)
        for lane in out_lanes + in_lanes:
            lanes[lane.id] = lane
        roadblocks[f"arm{a}_out"] = [lane.id for lane in out_lanes]
        roadblocks[f"arm{a}_in"] = [lane.id for lane in in_lanes]
        polygons[f"arm{a}_out"], polygons[f"arm{a}_in"] = out_poly, in_poly
        inbound[a], outbound[a] = in_lanes, out_lanes
        normal = np.array([-u[1], u[0]])
        edge_corners += [radius * u - normal * n_out * width, radius * u + normal * n_in * width]
        # A crosswalk just outside the junction on every arm, pedestrians walking across it.
        mid = (radius + 1.0 + 0.5 * cfg.crosswalk_width) * u
        reach_r, reach_l = n_out * width, n_in * width
        half = 0.5 * cfg.crosswalk_width
        crosswalks.append(
            np.array(
                [
                    mid - normal * reach_r - u * half,
                    mid - normal * reach_r + u * half,
                    mid + normal * reach_l + u * half,
                    mid + normal * reach_l - u * half,
                ]
            )
        )
        crossings.append(
            Crossing(
                mid - normal * (reach_r + cfg.sidewalk_offset), mid + normal * (reach_l + cfg.sidewalk_offset)
            )
        )
    hull = np.asarray(edge_corners)
    hull = hull[ConvexHull(hull).vertices]
    signalised = rng.random() >= cfg.unsignalised_probability
    route_options = []
    for a in range(num_arms):
        for b in range(num_arms):
            if a == b:
                continue
            turn = _turn_of(angles[a], angles[b])
            pairs = _lane_pairs(turn, len(inbound[a]), len(outbound[b]))
            block = f"conn_{a}_{b}"
            roadblocks[block] = []
            for i, j in pairs:
                start, end = inbound[a][i].centerline[-1], outbound[b][j].centerline[0]
                d_in = -np.array([np.cos(angles[a]), np.sin(angles[a])])
                d_out = np.array([np.cos(angles[b]), np.sin(angles[b])])
                reach = 0.45 * np.linalg.norm(end - start)
                centre = bezier(start, start + reach * d_in, end - reach * d_out, end, spacing=0.5)
                group = (a % 2 if num_arms == 4 else int(a == 1)) if signalised else None
                lane = Lane(
                    f"conn_{a}_{b}_{i}",
                    MapLayer.LANE_CONNECTOR,
                    centre,
                    width,
                    block,
                    limit,
                    turn=turn,
                    light_group=group,
                )
                lanes[lane.id] = lane
                roadblocks[block].append(lane.id)
                inbound[a][i].successors.append(lane.id)
                lane.successors.append(outbound[b][j].id)
            route_options.append(([f"arm{a}_in", block, f"arm{b}_out"], f"arm{a}_in"))
    intersection = _junction_area(
        hull,
        [lane for lane in lanes.values() if lane.layer == MapLayer.LANE_CONNECTOR],
        cfg.junction_kerb_margin,
    )
    return MapLayout(
        scene_type="intersection_4way" if num_arms == 4 else "intersection_t",
        lanes=lanes,
        roadblocks=roadblocks,
        roadblock_polygons=polygons,
        intersections=[intersection],
        crosswalks=crosswalks,
        crossings=crossings,
        num_light_groups=2 if signalised else 0,
        stop_setback=2.0 + cfg.crosswalk_width,  # the crosswalk spans 1 .. 1 + width m outside the junction
        route_options=route_options,
    )


def _junction_area(hull: np.ndarray, connectors: list[Lane], margin: float) -> np.ndarray:
    """The INTERSECTION polygon: the hull of the arms' mouths grown to hold every connector with a margin,
    so that a car turning on a connector keeps its corners on the drivable area (a kerb radius, not a chamfer)."""
    area = shapely.Polygon(hull)
    for lane in connectors:
        area = area.union(
            shapely.LineString(lane.centerline).buffer(0.5 * lane.width + margin, cap_style="flat")
        )
    area = (
        shapely.Polygon(area.exterior)
        if area.geom_type == "Polygon"
        else shapely.Polygon(area.convex_hull.exterior)
    )
    ring = np.asarray(area.simplify(0.05).exterior.coords)[:-1]
    return ring


def _lane_pairs(turn: str, n_in: int, n_out: int) -> list[tuple[int, int]]:
    """Which inbound lane feeds which outbound lane: left from the leftmost, right from the rightmost."""
    if turn == "left":
        return [(0, 0)]
    if turn == "right":
        return [(n_in - 1, n_out - 1)]
    return [(i, i) for i in range(min(n_in, n_out))]


def build_layout(scene_type: str, cfg: MapConfig, rng: np.random.Generator) -> MapLayout:
    builders = {
        "straight": lambda: build_road(cfg, rng, curved=False),
        "curve": lambda: build_road(cfg, rng, curved=True),
        "intersection_4way": lambda: build_junction(cfg, rng, 4),
        "intersection_t": lambda: build_junction(cfg, rng, 3),
    }
    if scene_type not in builders:
        raise ValueError(f"unknown scene type {scene_type!r}; allowed: {sorted(builders)}")
    return builders[scene_type]()
