"""Joint 10 Hz simulation of every road user in a log (the "real world" that scenes replay).

Path agents follow IDM behind the nearest obstacle on their corridor: other road users now, crossing
users predicted to enter the corridor within a few seconds (so agents yield), and stop lines of red (or
stoppable yellow) signals. The ego additionally changes lanes around blockages (see expert.py).

One step treats all A path agents at once on their padded paths (path_set.py); its floats are those of
the agent at a time formulation, which tests/test_world.py keeps as the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from operator import attrgetter

import numpy as np

from flowr2a.world.agents import Agent
from flowr2a.world.config import TrafficConfig
from flowr2a.world.path_set import PathSet
from flowr2a.world.scene import ObjectType
from flowr2a.world.traffic_lights import GREEN, RED, YELLOW, SignalPlan
from flowr2a.world.walkers import WalkerLines, step_walkers, walker_boxes

CROSSING_ANGLE = np.deg2rad(30)  # a user heading further than this off an agent's path crosses it
MOVING_SPEED = 0.3  # m/s: slower users are not predicted forward
BEHIND_WINDOW = 5.0  # m of path behind an agent on which others are projected
NEAR_MARGIN = 10.0  # m beyond the lookahead (radius, and path window ahead) in which others are projected
CORRIDOR_MARGIN = 0.3  # m added to the two half widths: how close beside the path a user still blocks it
BOUND_TOLERANCE = 1e-3  # m: far above the rounding of a distance (1e-12 m), so skipping is exact
REACH_MARGIN = 12.0  # m: a predicted intrusion counts if the agent could be this close to it by then
PREVIEW_MIN_DISTANCE = 10.0  # m: drivers look at least this far ahead for curves
PREVIEW_SAMPLES = 9


@dataclass(frozen=True)
class Routes:
    """What a log's road users follow and are, which no step changes: the path agents' paths, the
    walkers' lines, static poses, sizes. Build it once per log (Routes.of) and pass it to every step."""

    paths: PathSet  # row a: the path of agents[path_index[a]]
    path_index: np.ndarray  # (A,) position of each path agent in the agent list
    front: np.ndarray  # (A,) path reference point -> front bumper
    vehicles: np.ndarray  # (V,) path agents other than pedestrians (walkers keep clear of them)
    walkers: WalkerLines
    static_index: np.ndarray  # (S,) static objects and parked vehicles
    static_pose: np.ndarray  # (S, 3)
    sizes: np.ndarray  # (N, 3) length, width, height of every agent

    @classmethod
    def of(cls, agents: list[Agent]) -> Routes:
        path_index = [n for n, agent in enumerate(agents) if agent.kind == "path"]
        static_index = [n for n, agent in enumerate(agents) if agent.kind == "static"]
        return cls(
            paths=PathSet.of([agents[n].path for n in path_index]),
            path_index=np.array(path_index, dtype=int),
            front=np.array([agents[n].front for n in path_index], dtype=float),
            vehicles=np.array([n for n in path_index if agents[n].type != ObjectType.PEDESTRIAN], dtype=int),
            walkers=WalkerLines.of(agents),
            static_index=np.array(static_index, dtype=int),
            static_pose=np.array([agents[n].pose for n in static_index], dtype=float).reshape(-1, 3),
            sizes=np.array([agent.size for agent in agents], dtype=float).reshape(-1, 3),
        )


@dataclass(frozen=True)
class PathAgents:
    """The path agents' state at the start of a step, as (A,) columns in Routes.path_index order."""

    s: np.ndarray
    speed: np.ndarray
    lateral: np.ndarray
    heading_offset: np.ndarray
    pose: np.ndarray  # (A, 3) x, y, path heading at the agent's lateral offset
    on_path: np.ndarray  # (A, 3) the same on the path itself

    @classmethod
    def of(cls, agents: list[Agent], routes: Routes) -> PathAgents:
        state = attrgetter("s", "speed", "lateral", "heading_offset")
        s, speed, lateral, heading_offset = (
            np.array([state(agents[n]) for n in routes.path_index], dtype=float).reshape(-1, 4).T
        )
        offsets = np.stack([lateral, np.zeros_like(lateral)], axis=1)  # (A, 2)
        pose, on_path = routes.paths.pose_at(s, offsets).transpose(1, 0, 2)  # (A, 3) each
        return cls(s, speed, lateral, heading_offset, pose, on_path)


def box_states(agents: list[Agent], routes: Routes, drivers: PathAgents) -> np.ndarray:
    """(N, 5) box-centre x, y, heading, vx, vy of every agent now."""
    out = np.zeros((len(agents), 5))
    x, y, h = drivers.pose.T  # (A,) each
    h = h + drivers.heading_offset
    centre_offset = routes.front - 0.5 * routes.sizes[routes.path_index, 0]
    cos_h, sin_h = np.cos(h), np.sin(h)
    speed = drivers.speed
    out[routes.path_index] = np.stack(
        [x + centre_offset * cos_h, y + centre_offset * sin_h, h, speed * cos_h, speed * sin_h], axis=1
    )
    out[routes.walkers.index] = walker_boxes(routes.walkers, agents)
    out[routes.static_index, :3] = routes.static_pose
    return out


def crosses(heading: np.ndarray, path_heading: np.ndarray) -> np.ndarray:
    """Whether users heading `heading` cross a path heading `path_heading` there (broadcast)."""
    return np.abs(np.angle(np.exp(1j * (heading - path_heading)))) > CROSSING_ANGLE


def yield_times(cfg: TrafficConfig) -> np.ndarray:
    """(T,) look-ahead times [s] at which crossing users are predicted into the corridor."""
    return np.arange(1, int(cfg.yield_horizon / cfg.yield_step + 1e-9) + 1) * cfg.yield_step


def candidate_points(boxes: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where every user is now, then (user by user) where it will be at each yield time at its velocity:
    (C, 2) points, (C,) owner index and (C,) look-ahead time (0: now), C = N (1 + T)."""
    num, steps = len(boxes), len(times)
    predicted = boxes[:, None, :2] + times[None, :, None] * boxes[:, None, 3:5]  # (N, T, 2)
    points = np.concatenate([boxes[:, :2], predicted.reshape(-1, 2)])
    owner = np.concatenate([np.arange(num), np.repeat(np.arange(num), steps)])
    tau = np.concatenate([np.zeros(num), np.tile(times, num)])
    return points, owner, tau


def nearest_obstacles(
    routes: Routes, drivers: PathAgents, boxes: np.ndarray, cfg: TrafficConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(A,) gap to the nearest road user ahead on each path agent's corridor [m] (inf: none) and (A,) its
    speed along the path [m/s] (0 for a predicted intrusion); stop lines are `stop_line_obstacle`'s.

    Candidates are every other user's box centre now (boxes (N, 5)) and, for users crossing the agent's
    path and moving, their centres predicted at the yield times.
    """
    paths, sizes, lateral, here = routes.paths, routes.sizes, drivers.lateral, drivers.on_path
    moving = np.flatnonzero(np.hypot(boxes[:, 3], boxes[:, 4]) > MOVING_SPEED)  # (M,)
    yielding = np.zeros((len(paths), len(boxes)), dtype=bool)  # (A, N) crossing and moving users
    yielding[:, moving] = crosses(boxes[None, moving, 2], here[:, 2, None])
    points, owner, tau = candidate_points(boxes, yield_times(cfg))  # (C, 2), (C,), (C,)
    # Same-direction users count by where they are now, crossing and moving ones also by where they go.
    considered = (owner[None] != routes.path_index[:, None]) & ((tau == 0) | yielding[:, owner])  # (A, C)
    agent, cand = np.nonzero(considered)  # (P,) pairs, agent-major and in candidate order within an agent
    dx, dy = points[cand, 0] - here[agent, 0], points[cand, 1] - here[agent, 1]
    near = np.hypot(dx, dy) < cfg.obstacle_lookahead + NEAR_MARGIN
    agent, cand = agent[near], cand[near]
    user = owner[cand]
    corridor = 0.5 * (sizes[routes.path_index[agent], 1] + sizes[user, 1]) + CORRIDOR_MARGIN
    windows = paths.window(drivers.s - BEHIND_WINDOW, drivers.s + cfg.obstacle_lookahead + NEAR_MARGIN)
    # In the corridor (|d_p - lateral| < corridor) means within corridor + |lateral| of the window: only
    # points that may be are projected, the others could not be ahead anyway.
    reach = corridor + np.abs(lateral[agent]) + BOUND_TOLERANCE
    close = windows.distance_lower_bound(agent, points[cand]) < reach
    agent, cand, user, corridor = agent[close], cand[close], user[close], corridor[close]
    s_p, d_p = windows.project(agent, points[cand])  # (P,)
    s, speed = drivers.s[agent], drivers.speed[agent]
    length, width = sizes[user, 0], sizes[user, 1]
    # Along the path a same-direction user extends by half its length, a crossing one by its diagonal.
    owner_crossing = (tau[cand] > 0) | crosses(boxes[user, 2], here[agent, 2])
    half_extent = np.where(owner_crossing, 0.5 * np.hypot(length, width), 0.5 * length)
    gap = s_p - s - routes.front[agent] - half_extent
    ahead = (s_p > s) & (gap < cfg.obstacle_lookahead) & (np.abs(d_p - lateral[agent]) < corridor)
    # A predicted intrusion matters only where this agent could be by then.
    ahead &= (tau[cand] == 0) | (gap < speed * tau[cand] + REACH_MARGIN)
    return closest_ahead(paths, boxes, agent[ahead], cand[ahead], gap[ahead], s_p[ahead], owner, tau)


def closest_ahead(
    paths: PathSet,
    boxes: np.ndarray,
    agent: np.ndarray,
    cand: np.ndarray,
    gap: np.ndarray,
    s_p: np.ndarray,
    owner: np.ndarray,
    tau: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(A,) smallest gap of each agent's (agent, candidate) pairs ahead (the first of equal gaps in
    candidate order; inf: none) and (A,) the lead's speed along the agent's path where the lead projects
    (0 for a predicted intrusion)."""
    num = len(paths)
    gap_of = np.full((num, len(tau)), np.inf)  # (A, C), inf: not ahead
    gap_of[agent, cand] = gap
    s_of = np.zeros((num, len(tau)))
    s_of[agent, cand] = s_p
    rows = np.arange(num)
    k = gap_of.argmin(1)  # (A,)
    best_gap, lead = gap_of[rows, k], boxes[owner[k]]  # (A,), (A, 5)
    heading = paths.heading_at(rows, s_of[rows, k])
    along = lead[:, 3] * np.cos(heading) + lead[:, 4] * np.sin(heading)
    lead_speed = np.where(np.isfinite(best_gap) & (tau[k] == 0) & (along > 0.0), along, 0.0)
    return best_gap, lead_speed


def stop_line_obstacle(
    agent: Agent,
    gap: float,
    lead_speed: float,
    time: float,
    plan: SignalPlan | None,
    signals: dict[int, np.ndarray],
    cfg: TrafficConfig,
) -> tuple[float, float]:
    """(gap, lead speed) of the nearer of the obstacle `gap` ahead and a stop line it must stop at."""
    if plan is None or agent.driver.ignores_lights:
        return gap, lead_speed
    for s_stop, group in agent.stop_lines:
        stop_gap = s_stop - agent.s - agent.front
        if stop_gap < -0.5 or stop_gap > cfg.obstacle_lookahead:
            continue
        if group not in signals:  # one state per group and step, computed only where a stop line needs it
            signals[group] = plan.state(group, np.asarray(time))
        state = signals[group]
        stoppable = agent.speed**2 / (2.0 * agent.driver.comfort_decel) < stop_gap
        if state == RED or (state == YELLOW and stoppable):
            if max(stop_gap, 0.0) < gap:
                gap, lead_speed = max(stop_gap, 0.0), 0.0
        elif state == GREEN:
            continue
    return gap, lead_speed


def preview_curvature(paths: PathSet, s: np.ndarray, speed: np.ndarray, curve_preview: float) -> np.ndarray:
    """(A,) largest |curvature| over the next `curve_preview` seconds of travel (at least 10 m)."""
    reach = np.maximum(PREVIEW_MIN_DISTANCE, curve_preview * speed)  # (A,)
    # np.linspace(0, reach, K) per agent, by its own arithmetic (k * step, the end exact): a quarter of
    # the time of np.linspace with an array `stop`.
    distance = np.arange(PREVIEW_SAMPLES) * (reach / (PREVIEW_SAMPLES - 1))[:, None]  # (A, K)
    distance[:, -1] = reach
    ahead = s[:, None] + distance
    return np.abs(paths.curvature_at(ahead)).max(axis=1)


def idm_acceleration(agent: Agent, gap: float, lead_speed: float, time: float, curvature: float) -> float:
    """IDM acceleration behind an obstacle `gap` metres ahead, with the desired speed capped for the
    preview `curvature` (max |kappa| ahead, from preview_curvature)."""
    driver = agent.driver
    desired = driver.desired_speed
    if driver.brake_time is not None and time >= driver.brake_time:
        desired = driver.brake_speed
    v = agent.speed
    desired = min(desired, np.sqrt(driver.max_lateral_accel / max(curvature, 1e-4)))
    free = 1.0 - (v / max(desired, 0.1)) ** 4
    if np.isfinite(gap):
        dynamic = (
            driver.min_gap
            + v * driver.headway
            + v * (v - lead_speed) / (2.0 * np.sqrt(driver.max_accel * driver.comfort_decel))
        )
        interaction = (max(dynamic, driver.min_gap) / max(gap, 0.1)) ** 2
    else:
        interaction = 0.0
    accel = driver.max_accel * (free - interaction)
    if desired < v and driver.brake_time is not None and time >= driver.brake_time:
        accel = min(accel, -driver.comfort_decel * 1.6)  # a hard, deliberate slow-down
    return float(min(max(accel, -driver.max_decel), driver.max_accel))  # np.clip's value, without its cost


def step_agents(
    agents: list[Agent],
    time: float,
    dt: float,
    plan: SignalPlan | None,
    cfg: TrafficConfig,
    ego_behaviour=None,
    routes: Routes | None = None,
) -> np.ndarray:
    """Advance every path agent by dt; returns the boxes (N, 5) at `time` (before the step).

    `routes` is Routes.of(agents), built here when not given (pass it to build it once per log)."""
    routes = Routes.of(agents) if routes is None else routes
    drivers = PathAgents.of(agents, routes)
    boxes = box_states(agents, routes, drivers)
    gaps, lead_speeds = nearest_obstacles(routes, drivers, boxes, cfg)  # (A,) each
    curvature = preview_curvature(routes.paths, drivers.s, drivers.speed, cfg.curve_preview)  # (A,)
    signals: dict[int, np.ndarray] = {}
    path_agents = [agents[n] for n in routes.path_index]
    accels = []
    for a, agent in enumerate(path_agents):
        gap, lead_speed = stop_line_obstacle(agent, gaps[a], lead_speeds[a], time, plan, signals, cfg)
        accels.append(idm_acceleration(agent, gap, lead_speed, time, float(curvature[a])))
        # The ego moves sideways after all gaps were taken, as stepped one by one: those read `boxes`
        # and each agent's own offset only.
        if ego_behaviour is not None and agent.track_id == "ego":
            ego_behaviour.update_lateral(agent, agents, boxes, time, dt)
    vehicles = routes.vehicles
    step_walkers(
        routes.walkers, agents, boxes[vehicles], routes.sizes[vehicles], time, dt, cfg.walker_clearance
    )
    for agent, accel in zip(path_agents, accels):
        agent.accel = accel
        new_speed = max(0.0, agent.speed + accel * dt)
        agent.s += 0.5 * (agent.speed + new_speed) * dt
        agent.speed = new_speed
    return boxes
