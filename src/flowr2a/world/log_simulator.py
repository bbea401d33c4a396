"""Joint 10 Hz simulation of every road user in a log (the "real world" that scenes replay).

Path agents follow IDM behind the nearest obstacle on their corridor: other road users now, crossing
users predicted to enter the corridor within a few seconds (so agents yield), and stop lines of red (or
stoppable yellow) signals. The ego additionally changes lanes around blockages (see expert.py).
"""

from __future__ import annotations

import numpy as np

from flowr2a.world.agents import Agent
from flowr2a.world.config import TrafficConfig
from flowr2a.world.scene import ObjectType
from flowr2a.world.traffic_lights import GREEN, RED, YELLOW, SignalPlan


def box_states(agents: list[Agent], time: float) -> np.ndarray:
    """(N, 5) box-centre x, y, heading, vx, vy of every agent now."""
    out = np.zeros((len(agents), 5))
    for n, agent in enumerate(agents):
        if agent.kind == "path":
            x, y, h = agent.path.pose_at(np.asarray(agent.s), agent.lateral)
            h = h + agent.heading_offset
            centre_offset = agent.front - 0.5 * agent.size[0]
            out[n] = (
                x + centre_offset * np.cos(h),
                y + centre_offset * np.sin(h),
                h,
                agent.speed * np.cos(h),
                agent.speed * np.sin(h),
            )
        elif agent.kind == "walker":
            unit = (agent.end - agent.start) / np.linalg.norm(agent.end - agent.start)
            xy = agent.start + agent.walked * unit
            v = unit * agent.walk_speed * agent.walking
            out[n] = (xy[0], xy[1], np.arctan2(unit[1], unit[0]), v[0], v[1])
        else:
            out[n, :3] = agent.pose
    return out


def nearest_obstacle(
    i: int, agents: list[Agent], boxes: np.ndarray, time: float, plan: SignalPlan | None, cfg: TrafficConfig
) -> tuple[float, float]:
    """(gap to the nearest obstacle ahead on agent i's corridor [m], its speed along the path [m/s])."""
    agent = agents[i]
    others = np.array([j for j in range(len(agents)) if j != i])
    best_gap, best_speed = np.inf, 0.0
    if len(others):
        now = boxes[others]
        path_heading = agent.path.pose_at(np.asarray(agent.s))[2]
        crossing = np.abs(np.angle(np.exp(1j * (now[:, 2] - path_heading)))) > np.deg2rad(30)
        moving = np.hypot(now[:, 3], now[:, 4]) > 0.3
        times = np.arange(1, int(cfg.yield_horizon / cfg.yield_step + 1e-9) + 1) * cfg.yield_step
        yielding = crossing & moving  # same-direction users are handled by their current position
        predicted = now[yielding, None, :2] + times[None, :, None] * now[yielding, None, 3:5]  # (Jc, T, 2)
        points = np.concatenate([now[:, :2], predicted.reshape(-1, 2)])
        owners = np.concatenate([others, np.repeat(others[yielding], len(times))])
        tau = np.concatenate([np.zeros(len(others)), np.tile(times, int(yielding.sum()))])
        owner_crossing = np.concatenate([crossing, np.ones(len(tau) - len(others), dtype=bool)])
        here = agent.path.pose_at(np.asarray(agent.s))[:2]
        near = np.hypot(*(points - here).T) < cfg.obstacle_lookahead + 10.0
        s_p = np.full(len(points), -np.inf)
        d_p = np.full(len(points), np.inf)
        if near.any():
            s_p[near], d_p[near] = agent.path.project(
                points[near], (agent.s - 5.0, agent.s + cfg.obstacle_lookahead + 10.0)
            )
        sizes = np.array([agents[j].size for j in owners])
        # Along the path a same-direction user extends by half its length, a crossing one by its diagonal.
        half_extent = np.where(owner_crossing, 0.5 * np.hypot(sizes[:, 0], sizes[:, 1]), 0.5 * sizes[:, 0])
        corridor = 0.5 * (agent.size[1] + sizes[:, 1]) + 0.3
        gap = s_p - agent.s - agent.front - half_extent
        ahead = (s_p > agent.s) & (gap < cfg.obstacle_lookahead) & (np.abs(d_p - agent.lateral) < corridor)
        # A predicted intrusion matters only where this agent could be by then.
        ahead &= (tau == 0) | (gap < agent.speed * tau + 12.0)
        is_now = tau == 0
        if ahead.any():
            k = np.flatnonzero(ahead)[np.argmin(gap[ahead])]
            best_gap = gap[k]
            if is_now[k]:
                heading = agent.path.pose_at(np.asarray(s_p[k]))[2]
                best_speed = max(
                    0.0, boxes[owners[k], 3] * np.cos(heading) + boxes[owners[k], 4] * np.sin(heading)
                )
    if plan is not None and not agent.driver.ignores_lights:
        for s_stop, group in agent.stop_lines:
            gap = s_stop - agent.s - agent.front
            if gap < -0.5 or gap > cfg.obstacle_lookahead:
                continue
            state = plan.state(group, np.asarray(time))
            stoppable = agent.speed**2 / (2.0 * agent.driver.comfort_decel) < gap
            if state == RED or (state == YELLOW and stoppable):
                if max(gap, 0.0) < best_gap:
                    best_gap, best_speed = max(gap, 0.0), 0.0
            elif state == GREEN:
                continue
    return best_gap, best_speed


def idm_acceleration(agent: Agent, gap: float, lead_speed: float, time: float, curve_preview: float) -> float:
    driver = agent.driver
    desired = driver.desired_speed
    if driver.brake_time is not None and time >= driver.brake_time:
        desired = driver.brake_speed
    v = agent.speed
    ahead = agent.s + np.linspace(0.0, max(10.0, curve_preview * v), 9)
    curvature = float(np.abs(agent.path.curvature_at(ahead)).max())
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
    return float(np.clip(accel, -driver.max_decel, driver.max_accel))


def step_walker(
    walker: Agent, agents: list[Agent], boxes: np.ndarray, time: float, dt: float, clearance: float
) -> None:
    """Walk on along the line unless the next position is within `clearance` of a vehicle's box."""
    distance = float(np.linalg.norm(walker.end - walker.start))
    walker.walking = False
    if time < walker.walk_time or walker.walked >= distance:
        return
    unit = (walker.end - walker.start) / distance
    ahead = walker.start + min(distance, walker.walked + walker.walk_speed * dt) * unit
    for other, box in zip(agents, boxes):
        if other.kind != "path" or other.type == ObjectType.PEDESTRIAN:
            continue
        dx, dy = ahead - box[:2]
        along = abs(dx * np.cos(box[2]) + dy * np.sin(box[2]))
        across = abs(-dx * np.sin(box[2]) + dy * np.cos(box[2]))
        margin = clearance + 0.5 * walker.size[1]
        if along <= 0.5 * other.size[0] + margin and across <= 0.5 * other.size[1] + margin:
            return  # wait for it
    walker.walked = min(distance, walker.walked + walker.walk_speed * dt)
    walker.walking = True


def step_agents(
    agents: list[Agent],
    time: float,
    dt: float,
    plan: SignalPlan | None,
    cfg: TrafficConfig,
    ego_behaviour=None,
) -> np.ndarray:
    """Advance every path agent by dt; returns the boxes (N, 5) at `time` (before the step)."""
    boxes = box_states(agents, time)
    accels = {}
    for i, agent in enumerate(agents):
        if agent.kind != "path":
            continue
        gap, lead_speed = nearest_obstacle(i, agents, boxes, time, plan, cfg)
        accels[i] = idm_acceleration(agent, gap, lead_speed, time, cfg.curve_preview)
        if ego_behaviour is not None and agent.track_id == "ego":
            ego_behaviour.update_lateral(agent, agents, boxes, time, dt)
    for agent in agents:
        if agent.kind == "walker":
            step_walker(agent, agents, boxes, time, dt, cfg.walker_clearance)
    for i, accel in accels.items():
        agent = agents[i]
        agent.accel = accel
        new_speed = max(0.0, agent.speed + accel * dt)
        agent.s += 0.5 * (agent.speed + new_speed) * dt
        agent.speed = new_speed
    return boxes
