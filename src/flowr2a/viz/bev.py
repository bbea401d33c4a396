"""Bird's-eye view of one scene at t0, as NAVSIM's BEV plots.

Page coordinates in the ego frame (`ego_frame=True`): the ego rear axle at t0 is the origin and its x axis
(forward) points UP the page, its y axis (left) points LEFT, i.e. a point (x, y) is drawn at (-y, x); the
horizontal tick labels show y itself (positive to the left). With `ego_frame=False` the global frame is
drawn as it is (x right, y up), centred on the ego.

Only matplotlib's object API with the Agg canvas is used (no pyplot), so nothing global is touched and
nothing is shown: save with `ax.figure.savefig(path)`.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon
from matplotlib.path import Path as MplPath
from matplotlib.ticker import FuncFormatter

from flowr2a.world.road_map import DRIVABLE_LAYERS, MapLayer
from flowr2a.world.scene import ObjectType, Scene

# nuPlan's Chrysler Pacifica, rear-axle referenced (same numbers as flowr2a.sim.config.VehicleConfig).
EGO_FRONT = 4.049
EGO_REAR = 1.127
EGO_WIDTH = 2.297

DT = 0.1
FUTURE_EVERY = 5  # steps: object future centres and human-future markers every 0.5 s
VELOCITY_ARROW_SECONDS = 1.0  # an object's arrow reaches where it would be after this long

DRIVABLE_COLOR = "#dcdcdc"
LANE_EDGE_COLOR = "#9a9a9a"
ROUTE_TINT = "#9ecae1"
CROSSWALK_COLOR = "#7f7f7f"
ROUTE_COLOR = "#1f4e99"
RED_LIGHT = "#d62728"
GREEN_LIGHT = "#2ca02c"
EGO_COLOR = "#ff7f0e"
OBJECT_COLORS = {
    "vehicle": "#4c72b0",
    "pedestrian": "#8e44ad",
    "bicycle": "#17becf",
    "static": "#8c564b",
}
_STATIC_TYPES = (
    ObjectType.TRAFFIC_CONE,
    ObjectType.BARRIER,
    ObjectType.CZONE_SIGN,
    ObjectType.GENERIC_OBJECT,
)


def _object_class(object_type: int) -> str:
    if object_type == ObjectType.VEHICLE:
        return "vehicle"
    if object_type == ObjectType.PEDESTRIAN:
        return "pedestrian"
    if object_type == ObjectType.BICYCLE:
        return "bicycle"
    return "static"


def _box_corners(cx, cy, heading, length, width, front=None, rear=None) -> np.ndarray:
    """(4, 2) corners of an oriented box; `front`/`rear` measured from (cx, cy) override length / 2."""
    front = 0.5 * length if front is None else front
    rear = 0.5 * length if rear is None else rear
    c, s = np.cos(heading), np.sin(heading)
    local = np.array(
        [[front, 0.5 * width], [-rear, 0.5 * width], [-rear, -0.5 * width], [front, -0.5 * width]]
    )
    return np.stack([cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1]], axis=1)


class _Frame:
    """Global points -> page coordinates; ego-frame points -> page coordinates."""

    def __init__(self, scene: Scene, ego_frame: bool):
        self.scene = scene
        self.ego_frame = ego_frame
        self.origin = np.asarray(scene.ego_state[:2], dtype=np.float64)

    def page_from_ego(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        if self.ego_frame:
            return np.stack([-xy[..., 1], xy[..., 0]], axis=-1)
        return self.scene.poses_to_global(np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1))[
            ..., :2
        ]

    def page(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        if self.ego_frame:
            return self.page_from_ego(self.scene.to_ego_frame(xy))
        return xy

    def centre(self) -> np.ndarray:
        return np.zeros(2) if self.ego_frame else self.origin


def _visible(ring: np.ndarray, centre: np.ndarray, extent: float) -> bool:
    if len(ring) == 0:
        return False
    lo, hi = ring.min(axis=0), ring.max(axis=0)
    margin = extent * 1.05
    return bool(np.all(hi >= centre - margin) and np.all(lo <= centre + margin))


def _arrow_segments(line: np.ndarray, centre: np.ndarray, extent: float, spacing: float = 25.0):
    """(i, j) vertex pairs, about 1.5 m long, every `spacing` m of arc length, inside the view."""
    seg = np.hypot(*np.diff(line, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for s0 in np.arange(0.5 * spacing, arc[-1] - 2.0, spacing):
        i = int(np.searchsorted(arc, s0))
        j = int(np.searchsorted(arc, s0 + 1.5))
        i, j = min(i, len(line) - 2), min(max(j, i + 1), len(line) - 1)
        if np.all(np.abs(line[i] - centre) < extent) and np.hypot(*(line[j] - line[i])) > 1e-6:
            out.append((i, j))
    return out


def _light_connectors(scene: Scene) -> np.ndarray:
    """Polygon indices of the lane connectors that have a traffic light (an approximation: a Scene stores
    only red flags). A connector has a light when it is red at some step of the history or the horizon;
    a junction is signalised as a whole, so every connector whose centerline midpoint lies in an
    INTERSECTION polygon holding such a connector has one too (green, or yellow, all the time otherwise)."""
    road_map = scene.road_map
    ever_red = np.asarray(scene.red_lights).any(axis=0) | np.asarray(scene.red_lights_history).any(axis=0)
    connectors = road_map.indices(MapLayer.LANE_CONNECTOR)
    lit = {int(m) for m in connectors if ever_red[m]}
    if lit:
        midpoints = {}
        for m in connectors:
            line = road_map.centerline(m)
            if len(line):
                midpoints[int(m)] = line[len(line) // 2]
        for j in road_map.indices(MapLayer.INTERSECTION):
            area = MplPath(road_map.polygon(j))
            inside = [m for m, point in midpoints.items() if area.contains_point(point)]
            if any(m in lit for m in inside):
                lit.update(inside)
    return np.array(sorted(lit), dtype=np.int64)


def _draw_map(ax: Axes, scene: Scene, frame: _Frame, extent: float) -> tuple[bool, bool]:
    """Draw the map layers near the view; return whether (lights, crosswalks) were drawn."""
    road_map = scene.road_map
    centre = frame.centre()
    rings = {}
    for m in range(road_map.num_polygons):
        ring = frame.page(road_map.polygon(m))
        if _visible(ring, centre, extent):
            rings[m] = ring
    layers = road_map.polygon_layers

    drivable = [
        Polygon(r, closed=True) for m, r in rings.items() if layers[m] in [int(x) for x in DRIVABLE_LAYERS]
    ]
    ax.add_collection(
        PatchCollection(drivable, facecolor=DRIVABLE_COLOR, edgecolor="#c4c4c4", linewidth=0.6, zorder=1)
    )
    route = [
        Polygon(r, closed=True)
        for m, r in rings.items()
        if layers[m] in (MapLayer.LANE, MapLayer.LANE_CONNECTOR) and road_map.polygon_on_route[m]
    ]
    ax.add_collection(PatchCollection(route, facecolor=ROUTE_TINT, edgecolor="none", alpha=0.35, zorder=2))
    lanes = [Polygon(r, closed=True) for m, r in rings.items() if layers[m] == MapLayer.LANE]
    ax.add_collection(
        PatchCollection(lanes, facecolor="none", edgecolor=LANE_EDGE_COLOR, linewidth=0.6, zorder=3)
    )
    connectors = [Polygon(r, closed=True) for m, r in rings.items() if layers[m] == MapLayer.LANE_CONNECTOR]
    ax.add_collection(
        PatchCollection(
            connectors,
            facecolor="none",
            edgecolor=LANE_EDGE_COLOR,
            linewidth=0.35,
            linestyle=(0, (4, 3)),
            alpha=0.7,
            zorder=3,
        )
    )
    for m, r in rings.items():
        if layers[m] == MapLayer.CROSSWALK:
            ax.add_patch(
                Polygon(
                    r,
                    closed=True,
                    facecolor="none",
                    edgecolor=CROSSWALK_COLOR,
                    hatch="////",
                    linewidth=0.6,
                    zorder=3,
                )
            )

    # Lane centerlines, faint, with small arrowheads every ~25 m (inside the view) for the driving direction.
    for m in rings:
        if layers[m] not in (MapLayer.LANE, MapLayer.LANE_CONNECTOR):
            continue
        line = frame.page(road_map.centerline(m))
        if len(line) < 2:
            continue
        ax.plot(line[:, 0], line[:, 1], color="#b0b0b0", linewidth=0.5, linestyle=":", zorder=3)
        if layers[m] == MapLayer.LANE:
            for i, j in _arrow_segments(line, centre, extent):
                _arrow(ax, line[i], line[j], color="#8a8a8a", lw=0.6, scale=8, zorder=3)

    # Traffic lights at t0: each signalised connector's centerline and a stop bar at its entry.
    red_now = np.asarray(scene.red_lights[0], dtype=bool)
    lit = [m for m in _light_connectors(scene) if m in rings]
    for m in sorted(lit, key=lambda m: red_now[m]):  # red on top of green where connectors overlap
        line = frame.page(road_map.centerline(m))
        if len(line) < 2:
            continue
        color = RED_LIGHT if red_now[m] else GREEN_LIGHT
        ax.plot(
            line[:, 0], line[:, 1], color=color, linewidth=1.4, alpha=0.75, zorder=4, solid_capstyle="butt"
        )
        direction = line[1] - line[0]
        norm = np.hypot(*direction)
        if norm > 1e-9:
            normal = np.array([-direction[1], direction[0]]) / norm
            half = 1.4
            bar = np.stack([line[0] - half * normal, line[0] + half * normal])
            ax.plot(bar[:, 0], bar[:, 1], color=color, linewidth=3.0, zorder=4.5, solid_capstyle="butt")

    # The route centerline.
    route_line = frame.page(road_map.route_centerline)
    if len(route_line) >= 2:
        ax.plot(
            route_line[:, 0],
            route_line[:, 1],
            color=ROUTE_COLOR,
            linewidth=1.0,
            linestyle=(0, (6, 4)),
            alpha=0.8,
            zorder=5,
        )
    has_crosswalks = any(layers[m] == MapLayer.CROSSWALK for m in rings)
    return len(lit) > 0, has_crosswalks


def _draw_objects(ax: Axes, scene: Scene, frame: _Frame, extent: float) -> set[str]:
    """Draw the objects at t0 near the view; return the object classes drawn."""
    states0 = np.asarray(scene.object_states[0])
    valid0 = np.asarray(scene.object_valid[0], dtype=bool)
    centre = frame.centre()
    drawn = set()
    for k in range(len(scene.object_track_ids)):
        if not valid0[k]:
            continue
        x, y, heading, vx, vy = states0[k]
        length, width = scene.object_sizes[k, 0], scene.object_sizes[k, 1]
        name = _object_class(int(scene.object_types[k]))
        color = OBJECT_COLORS[name]
        page_centre = frame.page(np.array([x, y]))
        if np.any(np.abs(page_centre - centre) > extent + max(length, 5.0)):
            continue
        drawn.add(name)
        # Future centres, every 0.5 s, faint.
        future = np.asarray(scene.object_states[FUTURE_EVERY::FUTURE_EVERY, k, :2])
        future_valid = np.asarray(scene.object_valid[FUTURE_EVERY::FUTURE_EVERY, k], dtype=bool)
        if future_valid.any():
            pts = frame.page(future[future_valid])
            ax.scatter(pts[:, 0], pts[:, 1], s=5, color=color, alpha=0.35, linewidths=0, zorder=6)
        corners = frame.page(_box_corners(x, y, heading, length, width))
        ax.add_patch(
            Polygon(
                corners, closed=True, facecolor=color, edgecolor="black", linewidth=0.6, alpha=0.85, zorder=7
            )
        )
        # A tick from the centre to the front edge shows the heading even when the object stands still.
        nose = frame.page(np.array([x + 0.5 * length * np.cos(heading), y + 0.5 * length * np.sin(heading)]))
        ax.plot(
            [page_centre[0], nose[0]], [page_centre[1], nose[1]], color="white", linewidth=0.8, zorder=7.5
        )
        speed = float(np.hypot(vx, vy))
        if speed > 0.3:
            tip = frame.page(np.array([x, y]) + VELOCITY_ARROW_SECONDS * np.array([vx, vy]))
            _arrow(ax, page_centre, tip, color="black", lw=0.8, scale=7, zorder=8)
    return drawn


def _draw_ego(ax: Axes, scene: Scene, frame: _Frame) -> None:
    x0, y0, h0 = scene.ego_state[:3]
    corners = frame.page(_box_corners(x0, y0, h0, 0.0, EGO_WIDTH, front=EGO_FRONT, rear=EGO_REAR))
    ax.add_patch(
        Polygon(corners, closed=True, facecolor=EGO_COLOR, edgecolor="black", linewidth=1.2, zorder=10)
    )
    # front bumper emphasised, rear axle marked
    ax.plot(
        corners[[0, 3], 0],
        corners[[0, 3], 1],
        color="black",
        linewidth=2.5,
        zorder=10.5,
        solid_capstyle="butt",
    )
    origin = frame.page(np.array([x0, y0]))
    ax.plot(*origin, marker="+", color="black", markersize=5, zorder=10.5)

    human = np.asarray(scene.human_future[:, :2])
    line = frame.page_from_ego(np.concatenate([np.zeros((1, 2)), human]))
    marks = frame.page_from_ego(human[FUTURE_EVERY - 1 :: FUTURE_EVERY])
    ax.plot(line[:, 0], line[:, 1], color="black", linewidth=1.6, zorder=12)
    ax.plot(
        marks[:, 0],
        marks[:, 1],
        linestyle="none",
        marker="o",
        markersize=3.5,
        markerfacecolor="white",
        markeredgecolor="black",
        markeredgewidth=1.0,
        zorder=12.5,
    )


def _draw_trajectories(ax: Axes, frame: _Frame, trajectories, values, metric_name) -> None:
    trajs = np.asarray(trajectories, dtype=np.float64)
    if trajs.ndim != 3 or trajs.shape[-1] < 2:
        raise ValueError(f"trajectories must be (P, T, 3) ego-frame poses, got shape {trajs.shape}")
    num = trajs.shape[0]
    lines = frame.page_from_ego(np.concatenate([np.zeros((num, 1, 2)), trajs[..., :2]], axis=1))
    if values is None:
        ax.add_collection(LineCollection(list(lines), colors="#3b6fb6", linewidths=0.9, alpha=0.55, zorder=9))
        return
    vals = np.asarray(values, dtype=np.float64).reshape(-1)
    if vals.shape != (num,):
        raise ValueError(f"values must have one entry per trajectory ({num}), got shape {vals.shape}")
    finite = np.isfinite(vals)
    if finite.any() and vals[finite].min() >= 0.0 and vals[finite].max() <= 1.0:
        vmin, vmax = 0.0, 1.0
    elif finite.any():
        vmin, vmax = float(vals[finite].min()), float(vals[finite].max())
        if vmax <= vmin:
            vmin, vmax = vmin - 0.5, vmax + 0.5
    else:
        vmin, vmax = 0.0, 1.0
    cmap = colormaps["RdYlGn"]
    norm = Normalize(vmin=vmin, vmax=vmax)
    # NaN values first (grey, at the bottom), then ascending, so the best-valued lines lie on top.
    order = np.concatenate(
        [np.flatnonzero(~finite), np.flatnonzero(finite)[np.argsort(vals[finite], kind="stable")]]
    )
    # Worse lines are thinner and fainter, so that the good ones stand out.
    colors = [
        (0.6, 0.6, 0.6, 0.4) if not finite[i] else cmap(norm(vals[i]))[:3] + (0.45 + 0.5 * norm(vals[i]),)
        for i in order
    ]
    widths = [0.7 if not finite[i] else 0.7 + 1.1 * norm(vals[i]) for i in order]
    ax.add_collection(
        LineCollection(
            [lines[i] for i in order], colors=colors, linewidths=widths, zorder=9, capstyle="round"
        )
    )
    mappable = ScalarMappable(norm=norm, cmap=cmap)
    mappable.set_array([])
    colorbar = ax.figure.colorbar(mappable, ax=ax, fraction=0.046, pad=0.03)
    colorbar.set_label(metric_name or "value")


def _legend(ax: Axes, present: set[str], has_lights: bool, has_crosswalks: bool) -> None:
    handles = [
        Patch(facecolor=EGO_COLOR, edgecolor="black", label="ego (t0)"),
        Line2D(
            [], [], color="black", marker="o", markerfacecolor="white", markersize=4, label="human future"
        ),
        Line2D([], [], color=ROUTE_COLOR, linestyle=(0, (6, 4)), label="route centerline"),
        Patch(facecolor=ROUTE_TINT, alpha=0.6, label="on-route lanes"),
    ]
    for name, color in OBJECT_COLORS.items():
        if name in present:
            handles.append(Patch(facecolor=color, edgecolor="black", label=name))
    if has_lights:
        handles.append(Line2D([], [], color=RED_LIGHT, linewidth=2.5, label="red light (t0)"))
        handles.append(Line2D([], [], color=GREEN_LIGHT, linewidth=2.5, label="not red (t0)"))
    if has_crosswalks:
        handles.append(Patch(facecolor="none", edgecolor=CROSSWALK_COLOR, hatch="////", label="crosswalk"))
    ax.legend(handles=handles, loc="lower left", fontsize=6.5, framealpha=0.85, ncol=2, handlelength=1.8)


def draw_scene(
    scene: Scene,
    ax: Axes | None = None,
    trajectories=None,
    values=None,
    metric_name: str | None = None,
    extent: float = 60.0,
    ego_frame: bool = True,
    title: str | None = None,
) -> Axes:
    """Draw `scene` at t0 within `extent` m of the ego; optionally (P, T, 3) ego-frame trajectories
    coloured by `values` (P,) on 'RdYlGn' with a colorbar labelled `metric_name`. Returns the Axes."""
    if not np.isfinite(extent) or extent <= 0:
        raise ValueError(f"extent must be a positive number of metres, got {extent}")
    if values is not None and trajectories is None:
        raise ValueError("values were given without trajectories")
    if ax is None:
        figure = Figure(figsize=(8.5, 8.0), dpi=150, layout="constrained")
        FigureCanvasAgg(figure)
        ax = figure.add_subplot()
    frame = _Frame(scene, ego_frame)

    has_lights, has_crosswalks = _draw_map(ax, scene, frame, extent)
    present = _draw_objects(ax, scene, frame, extent)
    if trajectories is not None:
        _draw_trajectories(ax, frame, trajectories, values, metric_name)
    _draw_ego(ax, scene, frame)
    _legend(ax, present, has_lights, has_crosswalks)

    cx, cy = frame.centre()
    ax.set_xlim(cx - extent, cx + extent)
    ax.set_ylim(cy - extent, cy + extent)
    ax.set_aspect("equal", adjustable="box")
    ax.set_facecolor("white")
    if ego_frame:
        ax.xaxis.set_major_formatter(FuncFormatter(lambda u, _: f"{-u + 0.0:g}"))
        ax.set_xlabel("y [m]  (ego frame, left +)")
        ax.set_ylabel("x [m]  (ego frame, forward +)")
    else:
        ax.set_xlabel("x [m]  (global)")
        ax.set_ylabel("y [m]  (global)")
    ax.grid(True, color="#eeeeee", linewidth=0.5, zorder=0)
    ax.set_axisbelow(True)
    ax.tick_params(labelsize=7)
    if title is None:
        speed = float(np.hypot(*scene.ego_state[3:5]))
        title = f"{scene.scene_type}  |  {scene.log_token} frame {scene.frame_index}  |  v = {speed:.1f} m/s"
    ax.set_title(title, fontsize=9)
    return ax


def _arrow(ax, tail, tip, color: str, lw: float, scale: float, zorder: float) -> None:
    """A filled-head arrow from `tail` to `tip` (page coordinates), clipped to the axes."""
    ax.annotate(
        "",
        xy=tip,
        xytext=tail,
        arrowprops={
            "arrowstyle": "-|>",
            "color": color,
            "lw": lw,
            "mutation_scale": scale,
            "shrinkA": 0,
            "shrinkB": 0,
        },
        zorder=zorder,
        annotation_clip=True,
    )
