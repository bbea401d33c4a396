"""Hand-built scenes for rule tests: a straight road along +x, chosen objects, optional map extras.

Map (global frame = ego frame, rear axle at the origin heading +x at t0):
  forward roadblock y in [-7, 0]: right lane y in [-7, -3.5] (the ego's, centre -5.25), left lane [-3.5, 0]
  oncoming roadblock y in [0, 3.5]: one lane driven towards -x, not on the route
  route centerline: y = -5.25
"""

from __future__ import annotations

import numpy as np

from flowr2a.world.road_map import MapLayer, RoadMap, pack_ragged
from flowr2a.world.scene import ObjectType, Scene

EGO_Y = -5.25
STEPS = 61


def rect(x0, x1, y0, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def road_map(extra=(), lanes=None) -> RoadMap:
    """extra: (id, MapLayer, ring, on_route) polygons added to the straight road."""
    lanes = lanes or [("lane_right", rect(-60, 200, -7, -3.5)), ("lane_left", rect(-60, 200, -3.5, 0))]
    polygons = [
        ("rb_forward", MapLayer.ROADBLOCK, rect(-60, 200, -7, 0), False),
        ("rb_oncoming", MapLayer.ROADBLOCK, rect(-60, 200, 0, 3.5), False),
    ]
    polygons += [(name, MapLayer.LANE, ring, True) for name, ring in lanes]
    polygons += [("lane_oncoming", MapLayer.LANE, rect(-60, 200, 0, 3.5), False)]
    polygons += list(extra)
    vertices, offsets = pack_ragged([p[2] for p in polygons])
    cl_vertices, cl_offsets = pack_ragged([np.zeros((0, 2))] * len(polygons))
    return RoadMap(
        polygon_ids=tuple(p[0] for p in polygons),
        polygon_layers=np.array([p[1] for p in polygons], dtype=np.int8),
        polygon_on_route=np.array([p[3] for p in polygons]),
        polygon_vertices=vertices,
        polygon_offsets=offsets,
        centerline_vertices=cl_vertices,
        centerline_offsets=cl_offsets,
        speed_limits=np.full(len(polygons), 15.0),
        route_centerline=np.array([[-60.0, EGO_Y], [200.0, EGO_Y]]),
    )


def constant_velocity(x, y, vx=0.0, vy=0.0, heading=0.0):
    t = np.arange(STEPS) * 0.1
    states = np.zeros((STEPS, 5))
    states[:, 0], states[:, 1], states[:, 2] = x + vx * t, y + vy * t, heading
    states[:, 3], states[:, 4] = vx, vy
    return states


def straight_plan(speed: float, y: float = 0.0, accel: float = 0.0, num: int = 40) -> np.ndarray:
    """Ego-frame poses at constant acceleration along x (speed clipped at 0), lateral offset y."""
    t = np.arange(1, num + 1) * (4.0 / num)
    if accel < 0:
        stop = speed / -accel
        tc = np.minimum(t, stop)
        x = speed * tc + 0.5 * accel * tc**2
    else:
        x = speed * t + 0.5 * accel * t**2
    return np.stack([x, np.full(num, y), np.zeros(num)], axis=-1)


def make_scene(
    objects=(),
    ego_speed=10.0,
    ego_y=EGO_Y,
    ego_accel=0.0,
    extra=(),
    lanes=None,
    red=None,
    reference=None,
    human=None,
    history_accel=0.0,
) -> Scene:
    """objects: dicts with 'type' and 'states' (STEPS, 5) plus optional 'length', 'width', 'valid'."""
    rmap = road_map(extra, lanes)
    k = len(objects)
    states = np.zeros((STEPS, k, 5))
    valid = np.ones((STEPS, k), dtype=bool)
    sizes, types = np.zeros((k, 3)), np.zeros(k, dtype=np.int8)
    for i, obj in enumerate(objects):
        states[:, i] = obj["states"]
        valid[:, i] = obj.get("valid", True)
        sizes[i] = (obj.get("length", 4.5), obj.get("width", 2.0), 1.5)
        types[i] = obj["type"]
    past_t = np.arange(-15, 1) * 0.1
    past = np.zeros((16, 7))
    past[:, 0] = ego_speed * past_t + 0.5 * history_accel * past_t**2
    past[:, 1] = ego_y
    past[:, 3] = ego_speed + history_accel * past_t
    past[:, 5] = history_accel
    past[-1, 5] = ego_accel
    plan = straight_plan(ego_speed)
    red_lights = np.zeros((STEPS, rmap.num_polygons), dtype=bool)
    for name, steps in (red or {}).items():
        red_lights[steps, rmap.index_of(name)] = True
    return Scene(
        token=f"hand_{np.random.default_rng().integers(1 << 60)}",
        log_token="hand",
        frame_index=0,
        previous_token=None,
        scene_type="test",
        road_map=rmap,
        ego_state=past[-1].copy(),
        ego_history=past[[0, 5, 10, 15]].copy(),
        ego_past=past,
        human_future=plan if human is None else human,
        command=1,
        object_track_ids=tuple(f"track_{i}" for i in range(k)),
        object_types=types,
        object_sizes=sizes,
        object_states=states,
        object_valid=valid,
        object_history=np.repeat(states[:1], 16, axis=0),
        object_history_valid=np.ones((16, k), dtype=bool),
        red_lights=red_lights,
        red_lights_history=np.zeros((16, rmap.num_polygons), dtype=bool),
        reference_trajectory=plan if reference is None else reference,
        seed=0,
    )


VEHICLE, PEDESTRIAN, GENERIC = ObjectType.VEHICLE, ObjectType.PEDESTRIAN, ObjectType.GENERIC_OBJECT
