"""Reference (slow, obvious) NAVSIM PDM scorer: docs/scoring.md §2 - §4, with shapely polygons.

This is the test oracle for the fast batched scorer. Every trajectory is simulated on its own
(`simulate_reference`) and every rule is evaluated per step with plain loops, in the order in which the
path-dependent rules (the NC and TTC ignore lists) need it. It is independent of `flowr2a.sim`'s fast code;
only the contracts (ScorerConfig, ScoreResult, Scene, RoadMap) are shared.

Project decisions (beyond NAVSIM itself) implemented here:
* objects whose box intersects the ego footprint at step 0 are removed from all steps, for v1 and v2;
* a track's identity record (type, "stopped" test) is its first valid step; its centroid at step t is the
  box centre at step t;
* red lights are the on-route lane-connector polygons flagged in `scene.red_lights`; NC and TTC ignore them;
* `ttc_time` and `ego_area` follow docs/scoring.md §6 (see score_reference's docstring);
* the reference plan takes part in EP normalisation, pairwise or over the whole batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.signal import savgol_filter
from shapely.geometry import LineString, Point, Polygon

from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.reference.simulate import (
    AX,
    AY,
    HEADING,
    STATE_SIZE,
    VX,
    VY,
    YAW_ACCEL,
    YAW_RATE,
    X,
    Y,
    initial_state,
    simulate_reference,
    validate_poses,
    wrap_angle,
)
from flowr2a.sim.result import ScoreResult
from flowr2a.world.road_map import MapLayer
from flowr2a.world.scene import AGENT_TYPES, Scene

_AGENT_TYPE_VALUES = {int(t) for t in AGENT_TYPES}
_DEFAULT_CONFIG = ScorerConfig()  # frozen, so a shared default is safe


# ================================================================================================ map
class _ReferenceMap:
    """Shapely polygons of the scoring layers (CROSSWALK is ignored) and the route centerline."""

    def __init__(self, scene: Scene):
        road_map = scene.road_map
        self.polygons: dict[int, Polygon] = {}
        used_layers = {
            int(MapLayer.LANE),
            int(MapLayer.LANE_CONNECTOR),
            int(MapLayer.ROADBLOCK),
            int(MapLayer.INTERSECTION),
            int(MapLayer.CARPARK_AREA),
        }
        self.lanes: list[Polygon] = []
        self.on_route_lanes: list[Polygon] = []
        self.drivable: list[Polygon] = []
        self.intersections: list[Polygon] = []
        for m in range(road_map.num_polygons):
            layer = int(road_map.polygon_layers[m])
            if layer not in used_layers:
                continue
            ring = np.asarray(road_map.polygon(m), dtype=np.float64)
            if ring.ndim != 2 or ring.shape[0] < 3 or not np.all(np.isfinite(ring)):
                raise ValueError(
                    f"map polygon {road_map.polygon_ids[m]!r} has an invalid ring of shape {ring.shape}"
                )
            poly = Polygon(ring)
            shapely.prepare(poly)
            self.polygons[m] = poly
            if layer in (int(MapLayer.LANE), int(MapLayer.LANE_CONNECTOR)):
                self.lanes.append(poly)
                if bool(road_map.polygon_on_route[m]):
                    self.on_route_lanes.append(poly)
            if layer in (int(MapLayer.ROADBLOCK), int(MapLayer.INTERSECTION), int(MapLayer.CARPARK_AREA)):
                self.drivable.append(poly)
            if layer == int(MapLayer.INTERSECTION):
                self.intersections.append(poly)

        route = np.asarray(road_map.route_centerline, dtype=np.float64)
        if route.ndim != 2 or route.shape[1] != 2 or route.shape[0] < 2 or not np.all(np.isfinite(route)):
            raise ValueError(
                f"road_map.route_centerline must be a finite (K >= 2, 2) polyline, got {route.shape}"
            )
        self.centerline = LineString(route)

        # Red-light obstacles: only on-route lane connectors (NAVSIM adds those only).
        self.red_light_candidates = [
            m
            for m in range(road_map.num_polygons)
            if bool(road_map.polygon_on_route[m]) and m in self.polygons
        ]

    @staticmethod
    def contains(polygon: Polygon, point) -> bool:
        """Strict containment: a point on the boundary is outside."""
        return bool(polygon.contains(Point(float(point[0]), float(point[1]))))

    def in_any(self, polygons: list[Polygon], point) -> bool:
        return any(self.contains(poly, point) for poly in polygons)


# ============================================================================================ objects
def _box_polygon(cx: float, cy: float, heading: float, length: float, width: float) -> Polygon:
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    return Polygon(
        [
            (cx + hl * c - hw * s, cy + hl * s + hw * c),
            (cx - hl * c - hw * s, cy - hl * s + hw * c),
            (cx - hl * c + hw * s, cy - hl * s - hw * c),
            (cx + hl * c + hw * s, cy + hl * s - hw * c),
        ]
    )


@dataclass
class _TrackObservation:
    track: int  # index into scene.object_track_ids
    polygon: Polygon
    centroid: np.ndarray  # (2,) box centre at this step


class _ReferenceObjects:
    """Per-step object boxes (log replay), with the t0-overlap removal and per-track identity records."""

    def __init__(self, scene: Scene, ego_polygon_t0: Polygon, remove_t0_overlap: bool = True):
        states = np.asarray(scene.object_states, dtype=np.float64)
        valid = np.asarray(scene.object_valid, dtype=bool)
        sizes = np.asarray(scene.object_sizes, dtype=np.float64)
        types = np.asarray(scene.object_types)
        self.num_steps, self.num_tracks = valid.shape

        boxes: list[dict[int, Polygon]] = []
        for s in range(self.num_steps):
            step_boxes = {}
            for k in range(self.num_tracks):
                if not valid[s, k]:
                    continue
                x, y, h = states[s, k, 0], states[s, k, 1], states[s, k, 2]
                if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(h)):
                    raise ValueError(
                        f"object {scene.object_track_ids[k]!r} has a non-finite pose at step {s}"
                    )
                step_boxes[k] = _box_polygon(x, y, h, sizes[k, 0], sizes[k, 1])
            boxes.append(step_boxes)

        # v2 rule: drop tracks overlapping the ego at t0, from all steps (v1 keeps them).
        self.removed = set()
        if self.num_steps > 0 and remove_t0_overlap:
            for k, poly in boxes[0].items():
                if poly.intersects(ego_polygon_t0):
                    self.removed.add(k)

        # Identity record = first valid step.
        self.is_agent = np.zeros(self.num_tracks, dtype=bool)
        self.first_speed = np.full(self.num_tracks, np.nan)
        for k in range(self.num_tracks):
            self.is_agent[k] = int(types[k]) in _AGENT_TYPE_VALUES
            steps = np.flatnonzero(valid[:, k])
            if len(steps):
                s0 = steps[0]
                self.first_speed[k] = math.hypot(states[s0, k, 3], states[s0, k, 4])

        self.steps: list[list[_TrackObservation]] = []
        for s in range(self.num_steps):
            obs = []
            for k, poly in boxes[s].items():
                if k in self.removed:
                    continue
                obs.append(_TrackObservation(k, poly, states[s, k, :2].copy()))
            self.steps.append(obs)

    def at(self, step: int) -> list[_TrackObservation]:
        """Objects at `step`; none beyond the logged horizon."""
        if step < 0 or step >= self.num_steps:
            return []
        return self.steps[step]

    def is_stopped(self, track: int, threshold: float) -> bool:
        if not self.is_agent[track]:
            return True  # static objects always count as stopped
        return bool(self.first_speed[track] <= threshold)


# ================================================================================================ ego
@dataclass
class _EgoStep:
    rear: np.ndarray  # (2,)
    heading: float
    speed: float  # hypot(v_x, v_y)
    centre: np.ndarray  # (2,)
    corners: np.ndarray  # (4, 2) FL, RL, RR, FR
    polygon: Polygon
    front_bumper: LineString
    multiple_lanes: bool
    non_drivable: bool
    oncoming: bool  # centre not in any on-route lane / lane connector
    centre_in_intersection: bool
    rear_in_intersection: bool


def _ego_corners(state: np.ndarray, config: ScorerConfig) -> tuple[np.ndarray, np.ndarray]:
    vehicle = config.vehicle
    x, y, h = state[X], state[Y], state[HEADING]
    c, s = math.cos(h), math.sin(h)
    d = vehicle.rear_axle_to_center
    centre = np.array([x + d * c, y + d * s])
    hl, hw = vehicle.half_length, 0.5 * vehicle.width
    fwd = np.array([c, s])
    left = np.array([-s, c])
    corners = np.array(
        [
            centre + hl * fwd + hw * left,  # FL
            centre - hl * fwd + hw * left,  # RL
            centre - hl * fwd - hw * left,  # RR
            centre + hl * fwd - hw * left,  # FR
        ]
    )
    return centre, corners


def _ego_steps(states: np.ndarray, world_map: _ReferenceMap, config: ScorerConfig) -> list[_EgoStep]:
    out = []
    for t in range(states.shape[0]):
        st = states[t]
        centre, corners = _ego_corners(st, config)
        rear = np.array([st[X], st[Y]])

        # MULTIPLE_LANES: >1 lane polygon holds some corner, and no single lane polygon holds all four.
        lanes_touched = 0
        single_lane_holds_all = False
        for lane in world_map.lanes:
            inside = [world_map.contains(lane, corner) for corner in corners]
            if any(inside):
                lanes_touched += 1
            if all(inside):
                single_lane_holds_all = True
        multiple_lanes = lanes_touched > 1 and not single_lane_holds_all

        # NON_DRIVABLE: some corner outside every ROADBLOCK / INTERSECTION / CARPARK_AREA polygon.
        non_drivable = not all(world_map.in_any(world_map.drivable, corner) for corner in corners)

        out.append(
            _EgoStep(
                rear=rear,
                heading=float(st[HEADING]),
                speed=math.hypot(st[VX], st[VY]),
                centre=centre,
                corners=corners,
                polygon=Polygon(corners),
                front_bumper=LineString([corners[0], corners[3]]),
                multiple_lanes=multiple_lanes,
                non_drivable=non_drivable,
                oncoming=not world_map.in_any(world_map.on_route_lanes, centre),
                centre_in_intersection=world_map.in_any(world_map.intersections, centre),
                rear_in_intersection=world_map.in_any(world_map.intersections, rear),
            )
        )
    return out


def _relative_angle_deg(heading: float, origin: np.ndarray, target: np.ndarray) -> float:
    """Unsigned angle between the heading and the vector origin -> target, in degrees [0, 180]."""
    bearing = math.atan2(target[1] - origin[1], target[0] - origin[0])
    return math.degrees(abs(float(wrap_angle(bearing - heading))))


# ============================================================================================ metrics
def _no_at_fault_collision(ego: list[_EgoStep], objects: _ReferenceObjects, config: ScorerConfig):
    """NC (§3.1) over steps 0..T in order, with this proposal's ignore list. Returns (nc, first at-fault step)."""
    n_states = config.tracker.num_steps + 1
    nc = 1.0
    collision_step = -1
    ignore: set[int] = set()
    for t in range(n_states):
        e = ego[t]
        for obs in objects.at(t):
            if obs.track in ignore:
                continue
            if not e.polygon.intersects(obs.polygon):
                continue
            if e.speed <= config.stopped_speed_threshold:
                at_fault = False  # ego stopped
            elif objects.is_stopped(obs.track, config.stopped_speed_threshold):
                at_fault = True  # track stopped
            elif _relative_angle_deg(e.heading, e.rear, obs.centroid) > config.behind_angle_deg:
                at_fault = False  # rear collision
            elif e.front_bumper.intersects(obs.polygon):
                at_fault = True  # front collision
            else:
                at_fault = e.multiple_lanes or e.non_drivable  # lateral collision
            if at_fault:
                nc = min(nc, 0.0 if objects.is_agent[obs.track] else 0.5)
                if collision_step < 0:
                    collision_step = t
            else:
                ignore.add(obs.track)
    return nc, collision_step


def _ttc_pass(
    ego: list[_EgoStep],
    objects: _ReferenceObjects,
    config: ScorerConfig,
    steps,
    offsets,
) -> dict[int, list[int]]:
    """One TTC pass (§3.6) with its own ignore list. Returns {step t: [offsets k of each violation]}."""
    dt = config.tracker.dt
    violations: dict[int, list[int]] = {}
    ignore: set[int] = set()
    for t in steps:
        e = ego[t]
        if e.speed < config.ttc_stopped_speed_threshold:
            continue
        special_area = e.multiple_lanes or e.non_drivable or e.rear_in_intersection
        direction = np.array([math.cos(e.heading), math.sin(e.heading)])
        for k in offsets:
            shift = e.speed * direction * (k * dt)
            projected = Polygon(e.corners + shift)
            for obs in objects.at(t + k):
                if obs.track in ignore:
                    continue
                if not projected.intersects(obs.polygon):
                    continue
                angle = _relative_angle_deg(e.heading, e.rear, obs.centroid)
                ahead = angle < config.ahead_angle_deg
                behind = angle > config.behind_angle_deg
                if ahead or (special_area and not behind):
                    violations.setdefault(t, []).append(k)
                else:
                    ignore.add(obs.track)
    return violations


def _drivable_area_compliance(ego: list[_EgoStep]) -> float:
    return 0.0 if any(e.non_drivable for e in ego) else 1.0


def _driving_direction_compliance(
    ego: list[_EgoStep], config: ScorerConfig, exclude_intersections: bool
) -> float:
    horizon = int(config.ddc_horizon / config.tracker.dt)
    n = len(ego)
    oncoming_progress = np.zeros(n)
    for t in range(1, n):
        if not ego[t].oncoming:
            continue
        if exclude_intersections and ego[t].centre_in_intersection:
            continue
        oncoming_progress[t] = float(np.linalg.norm(ego[t].centre - ego[t - 1].centre))
    worst = 0.0
    for t in range(n):
        worst = max(worst, float(np.sum(oncoming_progress[max(0, t - horizon) : t + 1])))
    if worst < config.ddc_compliance_threshold:
        return 1.0
    if worst < config.ddc_violation_threshold:
        return 0.5
    return 0.0


def _traffic_light_compliance(ego: list[_EgoStep], scene: Scene, world_map: _ReferenceMap) -> float:
    red = np.asarray(scene.red_lights, dtype=bool)
    for t, e in enumerate(ego):
        for m in world_map.red_light_candidates:
            if red[t, m] and e.polygon.intersects(world_map.polygons[m]):
                return 0.0
    return 1.0


def _progress(ego: list[_EgoStep], world_map: _ReferenceMap) -> float:
    start = world_map.centerline.project(Point(ego[0].centre))
    end = world_map.centerline.project(Point(ego[-1].centre))
    return max(0.0, float(end - start))


def _lane_keeping(ego: list[_EgoStep], world_map: _ReferenceMap, config: ScorerConfig) -> float:
    limit = math.ceil(config.lane_keeping_horizon / config.tracker.dt)
    counter = 0
    for e in ego:
        if e.centre_in_intersection:
            continue  # neither incremented nor reset
        distance = world_map.centerline.distance(Point(e.centre))
        if distance > config.lane_keeping_deviation:
            counter += 1
        else:
            counter = 0
        if counter >= limit:
            return 0.0
    return 1.0


# ============================================================================================ comfort
def _sg(signal: np.ndarray, window: int, poly_order: int, deriv: int, dt: float) -> np.ndarray:
    window = min(window, len(signal))
    if deriv == 0:
        return savgol_filter(signal, window_length=window, polyorder=poly_order)
    return savgol_filter(signal, window_length=window, polyorder=poly_order, deriv=deriv, delta=dt)


def _unwrapped_heading(states: np.ndarray) -> np.ndarray:
    return np.unwrap(states[:, HEADING])


def _centre_lon_accel(states: np.ndarray, config: ScorerConfig) -> np.ndarray:
    """nuPlan's centre shift: a_x + d (omega^2 + alpha) (it adds only to x) [QUIRK]."""
    d = config.vehicle.rear_axle_to_center
    return states[:, AX] + d * (states[:, YAW_RATE] ** 2 + states[:, YAW_ACCEL])


def _within(values: np.ndarray, lo: float, hi: float) -> bool:
    return bool(np.all((values > lo) & (values < hi)))


def _comfort_v1(states: np.ndarray, config: ScorerConfig) -> float:
    """C (§3.8): rear-axle signals, acceleration windows = n, derivative windows = n, yaw window 5."""
    cb = config.comfort
    dt = config.tracker.dt
    n = states.shape[0]
    dec = cb.decimals
    ax, ay = states[:, AX], states[:, AY]

    lon_acc = np.round(_sg(ax, n, cb.accel_poly_order, 0, dt), dec)
    lat_acc = np.round(_sg(ay, n, cb.accel_poly_order, 0, dt), dec)
    # Jerk: the acceleration is smoothed with the default window, then differentiated with window n.
    mag = np.round(_sg(np.hypot(ax, ay), cb.accel_window, cb.accel_poly_order, 0, dt), dec)
    jerk = np.round(_sg(mag, n, cb.jerk_poly_order, 1, dt), dec)
    lon = np.round(_sg(ax, cb.accel_window, cb.accel_poly_order, 0, dt), dec)
    lon_jerk = np.round(_sg(lon, n, cb.jerk_poly_order, 1, dt), dec)
    heading = _unwrapped_heading(states)
    yaw_acc = np.round(_sg(heading, cb.yaw_window, cb.yaw_accel_poly_order, 2, dt), dec)
    yaw_rate = np.round(_sg(heading, cb.yaw_window, cb.yaw_rate_poly_order, 1, dt), dec)
    ok = (
        _within(lon_acc, cb.min_lon_accel, cb.max_lon_accel)
        and _within(lat_acc, -cb.max_abs_lat_accel, cb.max_abs_lat_accel)
        and _within(jerk, -cb.max_abs_jerk, cb.max_abs_jerk)
        and _within(lon_jerk, -cb.max_abs_lon_jerk, cb.max_abs_lon_jerk)
        and _within(yaw_acc, -cb.max_abs_yaw_accel, cb.max_abs_yaw_accel)
        and _within(yaw_rate, -cb.max_abs_yaw_rate, cb.max_abs_yaw_rate)
    )
    return 1.0 if ok else 0.0


def _comfort_v2(states: np.ndarray, config: ScorerConfig) -> float:
    """The six v2 checks of §3.7 on a state sequence (used by HC on history + simulation)."""
    cb = config.comfort
    dt = config.tracker.dt
    dec = cb.decimals
    centre_ax = _centre_lon_accel(states, config)
    centre_ay = states[:, AY]

    lon_acc = np.round(_sg(centre_ax, cb.accel_window, cb.accel_poly_order, 0, dt), dec)
    lat_acc = np.round(_sg(centre_ay, cb.accel_window, cb.accel_poly_order, 0, dt), dec)
    mag = np.round(
        _sg(np.hypot(states[:, AX], states[:, AY]), cb.accel_window, cb.accel_poly_order, 0, dt), dec
    )
    jerk = np.round(_sg(mag, cb.jerk_window, cb.jerk_poly_order, 1, dt), dec)
    lon_jerk = np.round(_sg(lon_acc, cb.jerk_window, cb.jerk_poly_order, 1, dt), dec)
    heading = _unwrapped_heading(states)
    yaw_acc = np.round(_sg(heading, cb.yaw_window, cb.yaw_accel_poly_order, 2, dt), dec)
    yaw_rate = np.round(_sg(heading, cb.yaw_window, cb.yaw_rate_poly_order, 1, dt), dec)
    ok = (
        _within(lon_acc, cb.min_lon_accel, cb.max_lon_accel)
        and _within(lat_acc, -cb.max_abs_lat_accel, cb.max_abs_lat_accel)
        and _within(jerk, -cb.max_abs_jerk, cb.max_abs_jerk)
        and _within(lon_jerk, -cb.max_abs_lon_jerk, cb.max_abs_lon_jerk)
        and _within(yaw_acc, -cb.max_abs_yaw_accel, cb.max_abs_yaw_accel)
        and _within(yaw_rate, -cb.max_abs_yaw_rate, cb.max_abs_yaw_rate)
    )
    return 1.0 if ok else 0.0


def _history_states(scene: Scene, config: ScorerConfig) -> np.ndarray:
    """(14, 11) logged past at t0-1.5 + 0.1 k, k = 0..13 (§3.9): 2 Hz log linearly interpolated,
    times < t0 only, then the last sample dropped. Steering, yaw rate and yaw acceleration are 0."""
    dt = config.tracker.dt
    hist = np.asarray(scene.ego_history, dtype=np.float64)  # (4, 7) at t0-1.5, -1.0, -0.5, 0
    n_hist = hist.shape[0]
    frame_interval = 0.5
    span = frame_interval * (n_hist - 1)  # 1.5 s
    knot_times = (np.arange(n_hist) - (n_hist - 1)) * frame_interval
    n_samples = round(span / dt)  # samples strictly before t0: k = 0..14
    sample_times = (np.arange(n_samples - 1) - n_samples) * dt  # drop the last one -> 14 samples
    out = np.zeros((len(sample_times), STATE_SIZE))
    out[:, X] = np.interp(sample_times, knot_times, hist[:, 0])
    out[:, Y] = np.interp(sample_times, knot_times, hist[:, 1])
    out[:, HEADING] = wrap_angle(np.interp(sample_times, knot_times, np.unwrap(hist[:, 2])))
    for col, src in ((VX, 3), (VY, 4), (AX, 5), (AY, 6)):
        out[:, col] = np.interp(sample_times, knot_times, hist[:, src])
    return out


def _history_comfort(states: np.ndarray, history: np.ndarray | None, config: ScorerConfig) -> float:
    if history is None:
        return 1.0
    return _comfort_v2(np.concatenate([history, states], axis=0), config)


def _ec_features(states: np.ndarray, config: ScorerConfig) -> tuple[np.ndarray, ...]:
    cb = config.comfort
    dt = config.tracker.dt
    dec = cb.decimals
    mag = np.round(
        _sg(np.hypot(states[:, AX], states[:, AY]), cb.accel_window, cb.accel_poly_order, 0, dt), dec
    )
    jerk = np.round(_sg(mag, cb.jerk_window, cb.jerk_poly_order, 1, dt), dec)
    heading = _unwrapped_heading(states)
    yaw_rate = np.round(_sg(heading, cb.yaw_window, cb.yaw_rate_poly_order, 1, dt), dec)
    yaw_acc = np.round(_sg(heading, cb.yaw_window, cb.ec_yaw_accel_poly_order, 2, dt), dec)
    return mag, jerk, yaw_rate, yaw_acc


def _extended_comfort(current: np.ndarray, previous: np.ndarray, config: ScorerConfig) -> float:
    """EC (§3.10): current[0 : n - shift] against previous[shift : n]."""
    cb = config.comfort
    shift = cb.ec_frame_shift
    n = current.shape[0]
    cur = _ec_features(current[: n - shift], config)
    prev = _ec_features(previous[shift:], config)
    thresholds = (cb.ec_max_accel_rms, cb.ec_max_jerk_rms, cb.ec_max_yaw_rate_rms, cb.ec_max_yaw_accel_rms)
    for a, b, limit in zip(cur, prev, thresholds):
        rms = math.sqrt(float(np.mean((a - b) ** 2)))
        if not rms <= limit:
            return 0.0
    return 1.0


# ========================================================================================= evaluation
def _evaluate(
    states: np.ndarray,
    scene: Scene,
    world_map: _ReferenceMap,
    objects: _ReferenceObjects,
    config: ScorerConfig,
    history: np.ndarray | None,
    full: bool = True,
    objects_v1: _ReferenceObjects | None = None,
) -> dict:
    """Every per-proposal metric except EP / EC / aggregates. `full=False`: multipliers and progress only."""
    n_steps = config.tracker.num_steps
    ego = _ego_steps(states, world_map, config)
    out = {}
    out["nc"], out["collision_step"] = _no_at_fault_collision(ego, objects, config)
    objects_v1 = objects_v1 or objects
    out["nc_v1"] = _no_at_fault_collision(ego, objects_v1, config)[0]
    out["dac"] = _drivable_area_compliance(ego)
    out["ddc"] = _driving_direction_compliance(ego, config, exclude_intersections=True)
    out["tlc"] = _traffic_light_compliance(ego, scene, world_map)
    out["progress"] = _progress(ego, world_map)
    if not full:
        return out

    out["ddc_v1"] = _driving_direction_compliance(ego, config, exclude_intersections=False)

    offsets = config.ttc_offsets
    max_offset = max(offsets)
    v2 = _ttc_pass(ego, objects, config, range(n_steps - max_offset + 1), offsets)
    out["ttc"] = 0.0 if v2 else 1.0
    out["ttc_step"] = min(v2) if v2 else -1
    v1 = _ttc_pass(ego, objects_v1, config, range(n_steps + 1), offsets)
    out["ttc_v1"] = 0.0 if v1 else 1.0

    timed = _ttc_pass(ego, objects, config, range(1, n_steps + 1), config.ttc_time_offsets)
    ttc_time = np.full(n_steps, config.ttc_time_horizon)
    for t, ks in timed.items():
        ttc_time[t - 1] = min(k * config.tracker.dt for k in ks)
    out["ttc_time"] = ttc_time

    out["lk"] = _lane_keeping(ego, world_map, config)
    out["c"] = _comfort_v1(states, config)
    out["hc"] = _history_comfort(states, history, config)

    stride = 5  # 0.5 s at 0.1 s
    area = np.zeros((n_steps // stride, 2), dtype=bool)
    for i, t in enumerate(range(stride, n_steps + 1, stride)):
        area[i] = (ego[t].non_drivable, ego[t].oncoming)
    out["ego_area"] = area
    return out


def _ego_progress(progress, mult_v2, mult_v1, config: ScorerConfig) -> tuple[np.ndarray, np.ndarray]:
    """EP v2 and v1 (§3.5) for one normalisation group (all arrays over that group)."""
    progress = np.asarray(progress, dtype=np.float64)
    mult_v2 = np.asarray(mult_v2, dtype=np.float64)
    mult_v1 = np.asarray(mult_v1, dtype=np.float64)
    threshold = config.progress_distance_threshold

    best = float(np.max(mult_v2 * progress))
    if best > threshold:
        ep = np.clip(progress / best, 0.0, 1.0)
    else:
        ep = np.ones_like(progress)

    best_v1 = float(np.max(mult_v1 * progress))
    if best_v1 > threshold:
        ep_v1 = mult_v1 * progress / best_v1
    else:
        ep_v1 = np.where(mult_v1 == 0.0, 0.0, 1.0)
    return ep, ep_v1


# ============================================================================================ inputs
def _validate_trajectories(trajectories, config: ScorerConfig) -> np.ndarray:
    try:
        arr = np.asarray(trajectories, dtype=np.float64)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"trajectories cannot be read as a numeric (P, N, 3) array: {exc}") from exc
    if arr.ndim == 0 or arr.shape[0] == 0:
        raise ValueError(f"trajectories is an empty set (shape {arr.shape})")
    n_steps = config.tracker.num_steps
    allowed = (n_steps // 5, n_steps)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[1] not in allowed:
        raise ValueError(
            f"trajectories have shape {arr.shape}; expected (P, {allowed[0]}, 3) or (P, {allowed[1]}, 3)"
        )
    if not np.all(np.isfinite(arr)):
        bad = sorted({int(i) for i in np.argwhere(~np.isfinite(arr))[:, 0]})
        raise ValueError(f"trajectories contain NaN or infinite values (trajectories {bad[:10]})")
    return arr


def _validate_previous(previous_states, num: int, config: ScorerConfig) -> np.ndarray | None:
    if previous_states is None:
        return None
    arr = np.asarray(previous_states, dtype=np.float64)
    expected = (num, config.tracker.num_steps + 1, STATE_SIZE)
    if arr.shape != expected:
        raise ValueError(f"previous_states has shape {arr.shape}, expected {expected}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("previous_states contains NaN or infinite values")
    return arr


def _validate_scene(scene: Scene, config: ScorerConfig) -> None:
    if not np.all(np.isfinite(np.asarray(scene.ego_state, dtype=np.float64))):
        raise ValueError("scene.ego_state contains NaN or infinite values")
    if not np.all(np.isfinite(np.asarray(scene.ego_history, dtype=np.float64))):
        raise ValueError("scene.ego_history contains NaN or infinite values")
    # 41 states plus the longest TTC projection must be logged: a truncated log would drop late hits.
    needed = config.tracker.num_steps + 1 + max(config.ttc_offsets + config.ttc_time_offsets)
    if scene.num_steps < needed:
        raise ValueError(f"scene has {scene.num_steps} object steps; the scorer needs at least {needed}")


# ============================================================================================== main
def score_reference(
    scene: Scene,
    trajectories,
    config: ScorerConfig = _DEFAULT_CONFIG,
    previous_states=None,
) -> ScoreResult:
    """Score P ego-frame trajectories ((P, 8, 3) at 0.5 s or (P, 40, 3) at 0.1 s) in one scene.

    * NC/DAC/DDC/TLC/TTC/LK/C/HC per proposal, EP normalised against the simulated reference plan
      (config.ep_normalisation: "pairwise" = [reference, i] per trajectory, "batch" = reference + all P).
    * ttc_time[p, t-1], t = 1..40: smallest k*dt (k in config.ttc_time_offsets) of a TTC violation at step t
      in a dedicated TTC pass (own ignore list), else config.ttc_time_horizon.
    * ego_area[p, i] = [NON_DRIVABLE, ONCOMING] at step 5 (i + 1).
    * EC from previous_states (P, 41, 11) when given, else NaN.
    * epdms uses the human filter (config.human_filter); the returned sub-score fields are unfiltered.
    """
    trajs = _validate_trajectories(trajectories, config)
    num = trajs.shape[0]
    previous = _validate_previous(previous_states, num, config)
    _validate_scene(scene, config)
    reference_plan = validate_poses(scene.reference_trajectory, config, "scene.reference_trajectory")

    world_map = _ReferenceMap(scene)
    _, t0_corners = _ego_corners(initial_state(scene), config)  # the logged ego footprint at t0
    objects = _ReferenceObjects(scene, Polygon(t0_corners))
    objects_v1 = _ReferenceObjects(scene, Polygon(t0_corners), remove_t0_overlap=False)
    history = _history_states(scene, config)

    states = np.stack([simulate_reference(scene, trajs[p], config) for p in range(num)])
    evals = [
        _evaluate(states[p], scene, world_map, objects, config, history, True, objects_v1) for p in range(num)
    ]
    ref_states = simulate_reference(scene, reference_plan, config)
    ref_eval = _evaluate(ref_states, scene, world_map, objects, config, None, False, objects_v1)

    def column(name, dtype=np.float64):
        return np.array([e[name] for e in evals], dtype=dtype)

    nc, dac, ddc, tlc = column("nc"), column("dac"), column("ddc"), column("tlc")
    progress = column("progress")
    mult_v2 = nc * dac * ddc * tlc
    nc_v1 = column("nc_v1")
    mult_v1 = nc_v1 * dac
    ref_mult_v2 = ref_eval["nc"] * ref_eval["dac"] * ref_eval["ddc"] * ref_eval["tlc"]
    ref_mult_v1 = ref_eval["nc_v1"] * ref_eval["dac"]

    # ---- EP
    ep = np.zeros(num)
    ep_v1 = np.zeros(num)
    if config.ep_normalisation == "pairwise":
        for p in range(num):
            e2, e1 = _ego_progress(
                [ref_eval["progress"], progress[p]],
                [ref_mult_v2, mult_v2[p]],
                [ref_mult_v1, mult_v1[p]],
                config,
            )
            ep[p], ep_v1[p] = e2[1], e1[1]
    else:  # "batch"
        e2, e1 = _ego_progress(
            np.concatenate([[ref_eval["progress"]], progress]),
            np.concatenate([[ref_mult_v2], mult_v2]),
            np.concatenate([[ref_mult_v1], mult_v1]),
            config,
        )
        ep, ep_v1 = e2[1:], e1[1:]

    ttc, ttc_v1 = column("ttc"), column("ttc_v1")
    lk, c, hc = column("lk"), column("c"), column("hc")

    # ---- safety-masked EP, normalised over the scored set
    safe = ep * ((nc == 1.0) & (ttc == 1.0))
    best_safe = float(np.max(safe))
    ep_safe = safe / best_safe if best_safe > 0.0 else np.zeros(num)

    # ---- EC
    if previous is None:
        ec = np.full(num, np.nan)
    else:
        ec = np.array([_extended_comfort(states[p], previous[p], config) for p in range(num)])

    # ---- aggregates
    w_ep1, w_ttc1, w_c = config.pdms_weights
    pdms = mult_v1 * (w_ep1 * ep_v1 + w_ttc1 * ttc_v1 + w_c * c) / (w_ep1 + w_ttc1 + w_c)
    w_ep, w_ttc, w_lk, w_hc, w_ec = config.epdms_weights
    base_weight = w_ep + w_ttc + w_lk + w_hc
    pdm_score = mult_v2 * (w_ep * ep + w_ttc * ttc + w_lk * lk + w_hc * hc) / base_weight

    # ---- human filter (epdms only)
    filtered = {"nc": nc, "dac": dac, "ddc": ddc, "tlc": tlc, "ep": ep, "ttc": ttc, "lk": lk, "hc": hc}
    filtered = {k: v.copy() for k, v in filtered.items()}
    if config.human_filter:
        human_plan = validate_poses(scene.human_poses, config, "scene.human_poses")
        human_states = simulate_reference(scene, human_plan, config)
        human = _evaluate(human_states, scene, world_map, objects, config, None, True, objects_v1)
        h_mult_v2 = human["nc"] * human["dac"] * human["ddc"] * human["tlc"]
        h_mult_v1 = human["nc_v1"] * human["dac"]
        h_ep, _ = _ego_progress([human["progress"]], [h_mult_v2], [h_mult_v1], config)
        human["ep"] = float(h_ep[0])
        for name in filtered:
            if human[name] == 0.0:
                filtered[name][:] = 1.0
    f = filtered
    f_mult = f["nc"] * f["dac"] * f["ddc"] * f["tlc"]
    f_sum = w_ep * f["ep"] + w_ttc * f["ttc"] + w_lk * f["lk"] + w_hc * f["hc"]
    epdms = np.where(
        np.isnan(ec),
        f_mult * f_sum / base_weight,
        f_mult * (f_sum + w_ec * np.nan_to_num(ec)) / (base_weight + w_ec),
    )

    return ScoreResult(
        nc=nc,
        nc_v1=nc_v1,
        dac=dac,
        ddc=ddc,
        ddc_v1=column("ddc_v1"),
        tlc=tlc,
        ttc=ttc,
        ttc_v1=ttc_v1,
        progress=progress,
        ep=ep,
        ep_v1=ep_v1,
        ep_safe=ep_safe,
        lk=lk,
        c=c,
        hc=hc,
        ec=ec,
        pdms=pdms,
        pdm_score=pdm_score,
        epdms=epdms,
        collision_step=column("collision_step", np.int64),
        ttc_step=column("ttc_step", np.int64),
        ttc_time=np.stack([e["ttc_time"] for e in evals]),
        ego_area=np.stack([e["ego_area"] for e in evals]),
        states=states,
    )
