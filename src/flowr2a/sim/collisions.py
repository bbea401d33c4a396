"""NC and TTC with NAVSIM's at-fault rules and per-proposal ignore lists, batched (§3.1, §3.6).

All contacts are found at once: a broad phase of bounding circles over (trajectory, step, track), then
exact rectangle tests at every projection offset. The ignore lists are path dependent, but only per
(trajectory, track): a track's contacts count until its first contact that is not at fault (NC) or not a
violation (TTC), in the order NAVSIM visits them -- so a minimum over event order replaces the loops.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.geometry import rectangles_intersect, relative_angle, separated_axes_overlap
from flowr2a.sim.state import HEADING, VX, VY
from flowr2a.world.scene import AGENT_TYPES, Scene


@dataclass
class Tracks:
    """The scored objects of a scene: those not overlapping the ego at t0 (NAVSIM v2 removes them)."""

    centre: np.ndarray  # (S, K, 2)
    heading: np.ndarray  # (S, K)
    half_extent: np.ndarray  # (K, 2)
    valid: np.ndarray  # (S, K)
    stopped: np.ndarray  # (K,) identity record: static type or speed <= threshold
    collision_value: np.ndarray  # (K,) NC value of an at-fault hit: 0 agents, 0.5 static objects
    removed: np.ndarray  # (K,) tracks dropped for touching the ego at t0

    @classmethod
    def from_scene(
        cls, scene: Scene, initial: np.ndarray, config: ScorerConfig, remove_t0_overlap: bool = True
    ) -> Tracks:
        """remove_t0_overlap: NAVSIM v2 drops the tracks touching the ego at t0 from all steps; v1 keeps them."""
        states, valid = scene.object_states, scene.object_valid.copy()
        half = 0.5 * scene.object_sizes[:, :2]
        k = len(scene.object_track_ids)
        vehicle = config.vehicle
        ego_centre = initial[:2] + vehicle.rear_axle_to_center * np.array(
            [np.cos(initial[2]), np.sin(initial[2])]
        )
        overlap = (
            rectangles_intersect(
                np.repeat(ego_centre[None], k, 0),
                np.full(k, initial[2]),
                np.repeat([[vehicle.half_length, 0.5 * vehicle.width]], k, 0),
                states[0, :, :2],
                states[0, :, 2],
                half,
            )
            & valid[0]
        )
        overlap &= remove_t0_overlap
        valid[:, overlap] = False
        first = np.where(valid.any(0), valid.argmax(0), 0)  # first step each track is seen
        identity = states[first, np.arange(k)]
        is_agent = np.isin(scene.object_types, [int(t) for t in AGENT_TYPES])
        speed = np.hypot(identity[:, 3], identity[:, 4])
        return cls(
            centre=states[:, :, :2],
            heading=states[:, :, 2],
            half_extent=half,
            valid=valid,
            stopped=~is_agent | (speed <= config.stopped_speed_threshold),
            collision_value=np.where(is_agent, 0.0, 0.5),
            removed=overlap,
        )


@dataclass
class Contacts:
    """Candidate (trajectory, step, track) triples and their exact contacts at each projection offset."""

    traj: np.ndarray  # (C,)
    step: np.ndarray  # (C,)
    track: np.ndarray  # (C,)
    hit: np.ndarray  # (C, O) bool: ego box at `step` shifted by offset o touches the track at step + o
    offsets: tuple[int, ...]


def find_contacts(states, centre, forward, tracks: Tracks, offsets, config: ScorerConfig) -> Contacts:
    """states (N, T, 11), centre / forward (N, T, 2): contacts for t = 0..T-1 at every offset."""
    t_count = states.shape[1]
    dt = config.tracker.dt
    reach = max(offsets)
    steps_total = tracks.centre.shape[0]
    vehicle = config.vehicle
    ego_radius = np.hypot(vehicle.half_length, 0.5 * vehicle.width)
    speed = np.hypot(states[..., VX], states[..., VY])  # (N, T)
    # Track circle over the window [t, t + reach]: bounding box of its valid centres plus its own radius.
    window = np.arange(t_count)[:, None] + np.arange(reach + 1)[None]  # (T, R)
    inside = window < steps_total
    window = np.minimum(window, steps_total - 1)
    pos = np.where(
        (tracks.valid[window] & inside[..., None])[..., None], tracks.centre[window], np.nan
    )  # (T,R,K,2)
    with warnings.catch_warnings():  # all-NaN windows: the track is not seen there
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanmin(pos, axis=1), np.nanmax(pos, axis=1)  # (T, K, 2)
    unseen = np.isnan(lo[..., 0])  # (T, K): the track is not seen in that window
    # Far away instead of NaN: NaN arithmetic is several times slower in the (N, T, K) broad phase.
    track_centre = np.where(unseen[..., None], 1e9, 0.5 * (lo + hi))
    track_radius = np.where(unseen, 0.0, 0.5 * np.linalg.norm(np.nan_to_num(hi - lo), axis=-1))
    track_radius += np.linalg.norm(tracks.half_extent, axis=-1)
    shift = 0.5 * reach * dt * speed  # (N, T): the projected boxes lie in a capsule around this point
    # float32 relative to the t0 position is ample for a conservative test (plus a centimetre of margin).
    origin = centre[0, 0]
    ego_x = (centre[..., 0] - origin[0] + shift * forward[..., 0]).astype(np.float32)
    ego_y = (centre[..., 1] - origin[1] + shift * forward[..., 1]).astype(np.float32)
    track_x = (track_centre[..., 0] - origin[0]).astype(np.float32)
    track_y = (track_centre[..., 1] - origin[1]).astype(np.float32)
    ego_r = (ego_radius + 0.01 + shift).astype(np.float32)  # (N, T)
    track_r = track_radius.astype(np.float32)  # (T, K)
    # Coarse: which (trajectory, track) pairs come near each other at all over the horizon (boxes of the
    # swept circles); fine: circle tests over the steps of those pairs only.
    seen = track_x < 1e8
    t_lo_x = np.where(seen, track_x - track_r, np.inf).min(0)
    t_hi_x = np.where(seen, track_x + track_r, -np.inf).max(0)
    t_lo_y = np.where(seen, track_y - track_r, np.inf).min(0)
    t_hi_y = np.where(seen, track_y + track_r, -np.inf).max(0)
    near = (
        ((ego_x - ego_r).min(1)[:, None] <= t_hi_x[None])
        & ((ego_x + ego_r).max(1)[:, None] >= t_lo_x[None])
        & ((ego_y - ego_r).min(1)[:, None] <= t_hi_y[None])
        & ((ego_y + ego_r).max(1)[:, None] >= t_lo_y[None])
    )  # (N, K)
    pair_traj, pair_track = np.nonzero(near)
    gap_x = ego_x[pair_traj] - track_x[:, pair_track].T  # (M, T)
    gap_y = ego_y[pair_traj] - track_y[:, pair_track].T
    reach = ego_r[pair_traj] + track_r[:, pair_track].T
    pair, step = np.nonzero(gap_x * gap_x + gap_y * gap_y <= reach * reach)
    traj, track = pair_traj[pair], pair_track[pair]
    hit = np.zeros((len(traj), len(offsets)), dtype=bool)
    extent = np.array([vehicle.half_length, 0.5 * vehicle.width])
    track_circle = np.linalg.norm(tracks.half_extent, axis=-1)[track]  # (C,)
    cand_centre, cand_forward = centre[traj, step], forward[traj, step]  # gathered once for every offset
    cand_speed = speed[traj, step]
    track_cos, track_sin = np.cos(tracks.heading), np.sin(tracks.heading)  # (S, K)
    limit2 = (ego_radius + track_circle) ** 2
    half_length, half_width = extent
    for o, offset in enumerate(offsets):
        target = np.minimum(step + offset, steps_total - 1)
        shift = cand_speed * (offset * dt)
        dx = tracks.centre[target, track, 0] - (cand_centre[:, 0] + shift * cand_forward[:, 0])
        dy = tracks.centre[target, track, 1] - (cand_centre[:, 1] + shift * cand_forward[:, 1])
        ok = (step + offset < steps_total) & tracks.valid[target, track] & (dx * dx + dy * dy <= limit2)
        idx = np.flatnonzero(ok)
        tgt, tk = target[idx], track[idx]
        hit[idx, o] = separated_axes_overlap(
            dx[idx],
            dy[idx],
            cand_forward[idx, 0],
            cand_forward[idx, 1],
            half_length,
            half_width,
            track_cos[tgt, tk],
            track_sin[tgt, tk],
            tracks.half_extent[tk, 0],
            tracks.half_extent[tk, 1],
        )
    return Contacts(traj, step, track, hit, tuple(offsets))


def no_at_fault_collisions(contacts: Contacts, states, pts, areas, tracks: Tracks, config: ScorerConfig):
    """(N,) NC in {0, 0.5, 1} and (N,) first at-fault step (-1: none)."""
    n = states.shape[0]
    sel = np.flatnonzero(contacts.hit[:, contacts.offsets.index(0)])
    tr, st, tk = contacts.traj[sel], contacts.step[sel], contacts.track[sel]
    speed = np.hypot(states[tr, st, VX], states[tr, st, VY])
    ego_stopped = speed <= config.stopped_speed_threshold
    track_centre = tracks.centre[st, tk]
    behind = relative_angle(pts["rear"][tr, st], pts["forward"][tr, st], track_centre) > np.deg2rad(
        config.behind_angle_deg
    )
    vehicle = config.vehicle
    bumper = pts["centre"][tr, st] + vehicle.half_length * pts["forward"][tr, st]
    front = rectangles_intersect(
        bumper,
        states[tr, st, HEADING],
        np.broadcast_to([0.0, 0.5 * vehicle.width], (len(sel), 2)),
        track_centre,
        tracks.heading[st, tk],
        tracks.half_extent[tk],
    )
    lateral_at_fault = areas.multiple_lanes[tr, st] | areas.non_drivable[tr, st]
    at_fault = ~ego_stopped & (tracks.stopped[tk] | (~behind & (front | lateral_at_fault)))
    first_innocent = _first_event(n, tracks.stopped.shape[0], tr[~at_fault], tk[~at_fault], st[~at_fault])
    counted = at_fault & (st < first_innocent[tr, tk])
    nc = np.ones(n)
    np.minimum.at(nc, tr[counted], tracks.collision_value[tk[counted]])
    first = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first, tr[counted], st[counted])
    return nc, np.where(first == np.iinfo(np.int64).max, -1, first)


@dataclass
class TTCEvents:
    traj: np.ndarray  # (V,) valid violations only
    step: np.ndarray
    offset: np.ndarray  # in steps


@dataclass
class TTCCandidates:
    """Every projected contact of a moving ego (at any offset of the contacts) and whether it is a TTC
    violation by NAVSIM's ahead / risky-area rule: what every `ttc_violations` call filters."""

    traj: np.ndarray  # (E,)
    step: np.ndarray
    track: np.ndarray
    offset: np.ndarray  # in steps
    violation: np.ndarray  # (E,) bool


def ttc_candidates(
    contacts: Contacts, states, pts, areas, tracks: Tracks, config: ScorerConfig
) -> TTCCandidates:
    rows, cols = [], []
    for o, offset in enumerate(contacts.offsets):
        idx = np.flatnonzero(contacts.hit[:, o])
        rows.append(idx)
        cols.append(np.full(len(idx), offset))
    idx, offset = np.concatenate(rows), np.concatenate(cols)
    tr, st, tk = contacts.traj[idx], contacts.step[idx], contacts.track[idx]
    moving = np.hypot(states[tr, st, VX], states[tr, st, VY]) >= config.ttc_stopped_speed_threshold
    tr, st, tk, offset = tr[moving], st[moving], tk[moving], offset[moving]
    target = tracks.centre[st + offset, tk]
    angle = relative_angle(pts["rear"][tr, st], pts["forward"][tr, st], target)
    ahead = angle < np.deg2rad(config.ahead_angle_deg)
    behind = angle > np.deg2rad(config.behind_angle_deg)
    risky_area = (
        areas.multiple_lanes[tr, st] | areas.non_drivable[tr, st] | areas.rear_in_intersection[tr, st]
    )
    return TTCCandidates(tr, st, tk, offset, ahead | (risky_area & ~behind))


def ttc_violations(
    candidates: TTCCandidates, offsets, first_step: int, last_step: int, n: int, k: int
) -> TTCEvents:
    """Counted TTC violations for steps first_step..last_step with the given projection offsets, over n
    trajectories and k tracks: per (trajectory, track) the violations before its first harmless event, in
    the order NAVSIM visits them (steps, then offsets)."""
    keep = (
        (candidates.step >= first_step) & (candidates.step <= last_step) & np.isin(candidates.offset, offsets)
    )
    tr, st, tk = candidates.traj[keep], candidates.step[keep], candidates.track[keep]
    offset, violation = candidates.offset[keep], candidates.violation[keep]
    order = (st - first_step) * len(offsets) + np.searchsorted(np.asarray(offsets), offset)
    first_harmless = _first_event(n, k, tr[~violation], tk[~violation], order[~violation])
    counted = violation & (order < first_harmless[tr, tk])
    return TTCEvents(tr[counted], st[counted], offset[counted])


def _first_event(n: int, k: int, traj, track, order) -> np.ndarray:
    """(N, K) smallest event order per (trajectory, track); max int where none."""
    first = np.full((n, k), np.iinfo(np.int64).max)
    np.minimum.at(first, (traj, track), order)
    return first
