"""The points of a named grid (conf/grid/<name>.yaml), each with the run fingerprint its run must have.

A report cell is looked up by fingerprint, not by labels: a finished run counts wherever its whole config
(training and inference knobs) equals the point's, whichever grid or search produced it, and a run with
any other knob changed never slips into the cell.
"""

from __future__ import annotations

import copy
import functools
import itertools
from dataclasses import dataclass
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf

from flowr2a.tracking import run_dirs  # noqa: F401  (the resolvers the configs use)
from flowr2a.tracking.knobs import fingerprints_of

CONF = Path(__file__).resolve().parents[3] / "conf"


@dataclass(frozen=True)
class Point:
    grid: str
    params: tuple[tuple[str, str], ...]  # the swept (key, value) pairs without the seed, in grid order
    seed: int
    run_fingerprint: str
    training_fingerprint: str = ""
    overrides: tuple[str, ...] = ()  # the command line that runs exactly this point (python train.py -m ...)

    def value(self, key: str) -> str:
        return dict(self.params)[key]


def sweep_params(grid: str) -> dict[str, list[str]]:
    """{key: [values]} of a grid's `hydra.sweeper.params`, values as the command line spells them."""
    path = CONF / "grid" / f"{grid}.yaml"
    if not path.is_file():
        names = sorted(p.stem for p in (CONF / "grid").glob("*.yaml"))
        raise ValueError(f"no grid named {grid!r}; available: {names}")
    params = OmegaConf.load(path).hydra.sweeper.params
    parser = OverridesParser.create()
    swept = {}
    for key, value in params.items():
        override = parser.parse_overrides([f"{key}={value}"])[0]
        swept[key] = list(override.sweep_string_iterator()) if override.is_sweep_override() else [str(value)]
    return swept


def _narrowed(base: list[str]) -> dict[str, list[str]]:
    """{key: [values]} of the overrides in `base` that set (or sweep) a single key."""
    overrides = OverridesParser.create().parse_overrides(list(base))
    return {
        o.key_or_group: list(o.sweep_string_iterator())
        if o.is_sweep_override()
        else [o.get_value_element_as_str()]
        for o in overrides
        if not o.is_delete()
    }


def grid_points(grid: str, base: list[str] = ()) -> list[Point]:
    """Every point of `grid` (every seed), composed as `python train.py -m grid=<grid> <base>` would."""
    return list(_points(grid, tuple(base)))


@functools.cache
def _points(grid: str, base: tuple[str, ...]) -> tuple[Point, ...]:
    """Composed once per process (a Hydra composition takes ~0.5 s; the config tree does not change
    while a report or a study runs)."""
    return tuple(point for point, _ in _configs(grid, list(base), copies=False))


def grid_configs(grid: str, base: list[str] = ()) -> list[tuple[Point, DictConfig]]:
    """(Point, composed config) of every point of `grid`. A config is shared by a point's seeds (its `seed`
    is the last one's): read anything but the seed."""
    return list(_configs(grid, list(base), copies=True))


def _configs(grid: str, base: list[str], copies: bool):
    """(Point, config) of every point: one Hydra composition per combination of the swept config-group
    choices (e.g. `cell`, `model`); the swept plain values (`sampling.cfg_scale=3`) are set afterwards, as
    Hydra sets command-line values after the defaults list — on a copy if `copies`, else on the shared
    composition (the config is then only valid until the next point)."""
    swept = sweep_params(grid)
    narrowed = {k: v for k, v in _narrowed(base).items() if k in swept}  # as on train.py's command line,
    swept |= narrowed  # an override of a swept key in `base` narrows it
    base = [o for o in base if o.split("=")[0].lstrip("+~") not in narrowed]
    seeds = [int(s) for s in swept.pop("seed", ["0"])]
    keys = list(swept)
    values_of = [k for k in keys if not _is_group(k)]
    compositions: dict[tuple[str, ...], tuple[DictConfig, dict]] = {}
    with initialize_config_dir(str(CONF), version_base=None):
        for values in itertools.product(*(swept[k] for k in keys)):
            params = tuple(zip(keys, values))
            overrides = [f"grid={grid}", *base, *(f"{k}={v}" for k, v in params)]
            choices = tuple(f"{k}={v}" for k, v in params if k not in values_of)
            if choices not in compositions:
                composition = compose("config", overrides=[f"grid={grid}", *base, *choices])
                original = {k: copy.deepcopy(OmegaConf.select(composition, k)) for k in values_of}
                compositions[choices] = composition, original
            composition, original = compositions[choices]
            cfg = copy.deepcopy(composition) if copies else composition
            for key, value in params:
                if key in values_of:
                    OmegaConf.update(cfg, key, copy.deepcopy(original[key]), merge=False)  # as composed
                    _set_value(cfg, key, value)
            for seed in seeds:  # the seed is a plain key: one config serves every seed
                cfg.seed = seed
                both = fingerprints_of(cfg)
                yield Point(
                    grid, params, seed, both["run_fingerprint"], both["training_fingerprint"],
                    (*overrides, f"seed={seed}"),
                ), cfg  # fmt: skip


def _is_group(key: str) -> bool:
    """Whether `key` selects a config group (a folder of conf/, e.g. `cell`, `model`, `hydra/launcher`)."""
    return (CONF / key.replace(".", "/")).is_dir()


def _set_value(cfg: DictConfig, key: str, value: str) -> None:
    """Set `key=value` as a Hydra command-line override sets a plain value (parsed by Hydra's grammar)."""
    override = OverridesParser.create().parse_overrides([f"{key}={value}"])[0]
    if override.is_add() or override.is_delete() or override.is_force_add():
        raise ValueError(f"grid sweeps set existing keys only; got {key}={value}")
    OmegaConf.update(cfg, key, override.value(), merge=True)
