"""Where road users start, how big they are and how fast they go (`world.road_users`): at the default the
world draws exactly what the inline constants drew before the node existed (the same draws of the same
ranges in the same order), stored runs and stores keep their fingerprints while the node is at its default
and any other value enters both, and bad values are refused naming the key."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import pytest
from conftest import composed
from omegaconf import open_dict

import flowr2a.world.generator as generator
from flowr2a.data.pipeline import job_from_config
from flowr2a.data.store_keys import store_configs, store_fingerprint
from flowr2a.fingerprint import canonical
from flowr2a.tracking.knobs import run_fingerprint, training_fingerprint
from flowr2a.world.config import LATER_MAP_KEYS, BoxSize, RoadUserConfig, WorldConfig

# Seed 3, train split, logs 0..16: every scene type and every kind of road user (the first cones: log 16).
PINNED_LOGS = range(17)
# The digest of each log's draws (below), made with the inline constants, before world.road_users and the
# later world.map keys (the code of aa4959a).
DRAW_DIGESTS = (
    "6634658bd2a19d7e", "23dba3d42bae0ab9", "6bf9bf2a7995556d", "d4063925ed35495d", "8911a1a12396fe01",
    "07731917820fd370", "7b366a7e0d5dc0e0", "93676d1d6e437e6f", "f21c0b2bf1bf8da1", "cda9a8cc8eb6ce5c",
    "36f35361201643cd", "11ddc903c6f47438", "099d192f039d812f", "e09be88b3d6d2dda", "988c7014c375114f",
    "728f69678bb38f29", "ae02a69db0b511b6",
)  # fmt: skip


def rounded(value):
    """Numbers as floats to 1e-6 (a draw's bounds include lane lengths, whose last bits may differ between
    CPUs' trigonometry), arrays as lists: a JSON-able form of a draw."""
    if isinstance(value, np.ndarray):
        return rounded(value.tolist())
    if isinstance(value, (list, tuple)):
        return [rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return round(float(value), 6)  # rng.uniform(-500, 500) and rng.uniform(-500.0, 500.0) draw alike
    return value


class RecordedDraws:
    """A numpy Generator that keeps every draw made from it: [method, arguments, keywords, result]."""

    def __init__(self, rng: np.random.Generator):
        self._rng, self.draws = rng, []

    def __getattr__(self, name: str):
        method = getattr(self._rng, name)

        def draw(*args, **kwargs):
            result = method(*args, **kwargs)
            self.draws.append([name, rounded(args), rounded(kwargs), rounded(result)])
            return result

        return draw


def log_draws(cfg: WorldConfig, log_index: int, monkeypatch) -> list:
    """Every draw `generate_log` makes for log `log_index` of seed 3's train split."""
    recorders = []
    log_rng = generator.log_rng

    def recording_rng(*key):
        recorders.append(RecordedDraws(log_rng(*key)))
        return recorders[-1]

    with monkeypatch.context() as patch:
        patch.setattr(generator, "log_rng", recording_rng)
        generator.generate_log(cfg, 3, "train", log_index)
    return recorders[0].draws


def digest(draws: list) -> str:
    return hashlib.sha256(json.dumps(draws).encode()).hexdigest()[:16]


def ranges_of(users: RoadUserConfig) -> dict[str, list[float]]:
    """Every (low, high) range of the config, box sizes per axis, by its dotted key."""
    ranges = {}
    for f in dataclasses.fields(users):
        value = getattr(users, f.name)
        if isinstance(value, BoxSize):
            for axis in ("length", "width", "height"):
                ranges[f"{f.name}.{axis}"] = list(getattr(value, axis))
        elif isinstance(value, tuple):
            ranges[f.name] = list(value)
    return ranges


def test_the_default_road_users_draw_what_the_inline_constants_drew(monkeypatch):
    draws = [log_draws(WorldConfig(), i, monkeypatch) for i in PINNED_LOGS]
    assert tuple(digest(d) for d in draws) == DRAW_DIGESTS
    # ... and the pinned logs draw from every range of the node (a range two keys share counts for both)
    drawn = {json.dumps(d[1]) for log in draws for d in log if d[0] == "uniform"}
    missing = [key for key, bounds in ranges_of(RoadUserConfig()).items() if json.dumps(bounds) not in drawn]
    assert not missing, missing


def test_a_changed_range_changes_the_draws(monkeypatch):
    users = dataclasses.replace(RoadUserConfig(), vehicle_speed_fraction=(0.5, 0.9))
    changed = log_draws(WorldConfig(road_users=users), 0, monkeypatch)
    assert digest(changed) != DRAW_DIGESTS[0]
    assert ["uniform", [0.5, 0.9], {}] in [d[:3] for d in changed]


def without_road_users(cfg):
    """The composed config as it was before world.road_users existed."""
    with open_dict(cfg):
        del cfg.world.road_users
    return cfg


def test_the_training_and_run_fingerprints_take_road_users_only_off_their_default():
    default = composed()
    assert run_fingerprint(default) == run_fingerprint(without_road_users(composed()))
    assert training_fingerprint(default) == training_fingerprint(without_road_users(composed()))
    # the default spelled with whole numbers draws the same world: the same fingerprint
    assert run_fingerprint(composed("world.road_users.lead_gap=[10,45]")) == run_fingerprint(default)
    for key, value in (("lead_gap", "[10.0,50.0]"), ("vehicle_size.width", "[1.8,2.0]")):
        override = f"world.road_users.{key}={value}"
        changed = composed(override)
        assert training_fingerprint(changed) != training_fingerprint(default), override
        assert run_fingerprint(changed) != run_fingerprint(default), override


def test_the_store_fingerprint_takes_road_users_only_off_their_default():
    job, vocab = job_from_config(composed())
    world = canonical(store_configs(job, vocab, "train")["world"])
    before = {k: v for k, v in canonical(job.world).items() if k != "road_users"}  # as before the node
    before["map"] = {k: v for k, v in before["map"].items() if k not in LATER_MAP_KEYS}  # and the map keys
    assert world == before
    changed, _ = job_from_config(composed("world.road_users.bicycle_speed_limit=[3.0,7.0]"))
    assert "road_users" in canonical(store_configs(changed, vocab, "train")["world"])
    assert store_fingerprint(changed, vocab, "train") != store_fingerprint(job, vocab, "train")


@pytest.mark.parametrize(
    "node, message",
    [
        ({"lead_gap": [45.0, 10.0]}, r"world.road_users.lead_gap=\[45.0, 10.0\] is an empty range"),
        ({"lead_gap": [-5.0, 10.0]}, r"world.road_users.lead_gap=\[-5.0, 10.0\] must be .* 0 <= low <= high"),
        ({"vehicle_spacing": -1.0}, r"world.road_users.vehicle_spacing=-1.0 must be >= 0"),
        (
            {"cone_size": {"length": [0.0, 0.4], "width": [0.35, 0.45], "height": [0.6, 0.8]}},
            r"world.road_users.cone_size.length=\[0.0, 0.4\] must be \[low, high\] with 0 < low <= high",
        ),
        ({"static_on_ego_lane_probability": 1.5}, r"static_on_ego_lane_probability=1.5 must be in \[0, 1\]"),
        ({"cone_count": 0}, r"world.road_users.cone_count=0 must be >= 1"),
        ({"walker_speed": [1.0, 1.6]}, r"unknown keys \['walker_speed'\] in world.road_users"),
    ],
)
def test_bad_road_user_values_are_named(node, message):
    with pytest.raises(ValueError, match=message):
        WorldConfig.from_dict({"road_users": node})


def test_ranges_that_may_be_negative_are_accepted():
    users = RoadUserConfig(static_lateral_offset=(-1.0, -0.2), pedestrian_start_time=(-6.0, -3.0))
    assert users.static_lateral_offset == (-1.0, -0.2)
    with pytest.raises(ValueError, match=r"world.road_users.jaywalker_start_time=\[2.0, 1.0\] must be"):
        RoadUserConfig(jaywalker_start_time=(2.0, 1.0))


# --- the layout's placement and road shape ranges, later keys of world.map ------------------------------
def without_later_map_keys(cfg):
    """The composed config as it was before the LATER_MAP_KEYS of world.map existed."""
    with open_dict(cfg):
        for key in LATER_MAP_KEYS:
            del cfg.world.map[key]
    return cfg


def test_the_fingerprints_take_the_later_map_keys_only_off_their_default():
    default = composed()
    assert run_fingerprint(default) == run_fingerprint(without_later_map_keys(composed()))
    assert training_fingerprint(default) == training_fingerprint(without_later_map_keys(composed()))
    job, vocab = job_from_config(default)
    stored_map = canonical(store_configs(job, vocab, "train")["world"])["map"]
    assert stored_map == {k: v for k, v in canonical(job.world.map).items() if k not in LATER_MAP_KEYS}
    for override in ("world.map.placement_offset=[-100.0,100.0]", "world.map.curve_lead_in=[20.0,90.0]"):
        changed = composed(override)
        assert training_fingerprint(changed) != training_fingerprint(default), override
        changed_job, _ = job_from_config(changed)
        before, after = (store_fingerprint(j, vocab, "train") for j in (job, changed_job))
        assert after != before, override


def test_the_placement_ranges_place_the_layout():
    """A layout drawn in a smaller square lies in it: the offset range is what generate_log reads."""
    world = WorldConfig.from_dict({"map": {"placement_offset": [-1.0, 1.0], "placement_heading": [0.0, 0.0]}})
    far = WorldConfig.from_dict({"map": {"placement_offset": [400.0, 500.0]}})
    near_scene = generator.generate_log(world, 0, "train", 0)[0]
    far_scene = generator.generate_log(far, 0, "train", 0)[0]
    assert np.abs(near_scene.road_map.polygon_vertices).max() < 400.0
    assert np.abs(far_scene.road_map.polygon_vertices).min() > 100.0
