"""One source for every default: the YAML in conf/ is what every run uses, so each config dataclass's
defaults equal what its group's YAML sets, field by field, nested dataclasses included, and the YAML sets
every field (CODE_ONLY below lists the few it does not, and why). One case per (group, field): a failure
names both.

A default that disagrees with the YAML changes no run (the composed config wins), but it misleads whoever
reads the code or builds a config in Python, and a test on `Config()` then tests a model no run trains."""

from __future__ import annotations

import dataclasses
import functools
import typing
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import composed
from hydra.utils import get_object
from omegaconf import OmegaConf

from flowr2a.planners import REGISTRY

CONF = Path(__file__).resolve().parents[1] / "conf"


@dataclass(frozen=True)
class Group:
    """A node of a composed config and the dataclass it is built into."""

    name: str  # the case id's prefix: the group, with its option where it is not the default one
    node: str  # dotted key of the node in the composed config
    config: str  # "module:Class" of the dataclass (imported by name: a moved class fails its group only)
    overrides: tuple[str, ...] = ()
    primary: str = "config"  # conf/<primary>.yaml is composed
    known_mismatches: tuple[tuple[str, str], ...] = ()  # (field path, why): strict xfails

    @property
    def cls(self) -> type:
        return get_object(self.config.replace(":", "."))


# conf/model/default.yaml's reward encoder is the small CPU one; RewardEncoderConfig() keeps the reference
# sizes, conf/model/paper.yaml's (its own group below checks them), which tests/test_reward_encoder.py
# pins: the default model's sizes are strict xfails, so that aligning them fails here until this is updated.
PINNED = "RewardEncoderConfig() keeps the reference sizes (model=paper): tests/test_reward_encoder.py pins them"
REWARD_ENCODER_SIZES = ("embed_dim", "cond_dim", "continuous_hidden", "array_hidden", "fusion_hidden")


def baseline_groups() -> list[Group]:
    """One group per baseline of the planner registry, its config dataclass the one its model is built
    from (the type of the model's `cfg`): a new planner is checked without being listed here."""
    groups = []
    for entry in REGISTRY.values():
        if entry.kind != "flowr2a":
            config = typing.get_type_hints(entry.model_class().__init__)["cfg"]
            option = f"model={entry.config_option}"
            groups.append(Group(option, "model", f"{config.__module__}:{config.__name__}", (option,)))
    return groups


GROUPS = (
    Group("world", "world", "flowr2a.world.config:WorldConfig"),
    Group("sim", "sim", "flowr2a.sim.config:ScorerConfig"),
    Group("features", "features", "flowr2a.data.features:FeatureConfig"),
    Group("vocab", "vocab", "flowr2a.data.vocabulary:VocabConfig"),
    Group("data", "data", "flowr2a.data.config:DataConfig"),
    Group("pair_draws", "pair_draws", "flowr2a.data.config:PairDrawsConfig"),
    Group("model", "model", "flowr2a.models.flowr2a:FlowR2AConfig",
          known_mismatches=tuple((f"reward_encoder.{name}", PINNED) for name in REWARD_ENCODER_SIZES)),
    Group("model=paper:reward_encoder", "model.reward_encoder",
          "flowr2a.models.reward_encoder:RewardEncoderConfig", ("model=paper",)),
    *baseline_groups(),
    Group("sampling", "sampling", "flowr2a.models.sampling_config:SamplingConfig"),
    Group("stage2_sampling", "stage2_sampling", "flowr2a.models.sampling_config:SamplingConfig"),
    Group("stages", "stages", "flowr2a.training.stages:StagesConfig"),
    Group("losses", "losses", "flowr2a.training.flowr2a_module:LossConfig"),
    Group("optim", "optim", "flowr2a.training.planner_module:OptimConfig"),
    Group("evaluation", "evaluation", "flowr2a.evaluation.proposal_metrics:EvaluationConfig"),
    Group("conditioning", "conditioning", "flowr2a.evaluation.conditioning:ConditioningConfig",
          primary="conditioning"),
    Group("stats", "stats", "flowr2a.sim.world_statistics:StatsConfig", primary="world_stats"),
)  # fmt: skip
# Not here: conf/reward/*.yaml build a RewardVariant, which has no default to agree with (a variant is data:
# its name and specs are required; a RewardSpec's defaults are what a spec leaves out, e.g. noise: false);
# conf/trainer, conf/logger and `tracking` are read key by key (Lightning's Trainer, the logger factory,
# the run store), not built into a dataclass.

# Fields no YAML sets, by (dataclass, field), and why.
FEATURES = "PerceptionConfig.from_features takes it from conf/features, whatever a model node says"
PARTS = "FlowR2AConfig.from_dict derives it from the perception and reward encoder: sizes that must agree"
CODE_ONLY = {
    **{("PerceptionConfig", name): FEATURES for name in (
        "in_channels", "input_shape", "ego_status_dim", "bev_shape", "num_agents", "num_poses",
        "agent_x_range", "agent_y_range")},
    **{("FlowDecoderConfig", name): PARTS for name in ("d_cond", "d_context", "num_waypoints")},
    **{("SelectorConfig", name): PARTS
       for name in ("d_context", "d_bev", "num_waypoints", "x_range", "y_range")},
    ("HydraMDPConfig", "num_vocab"): "HydraMDPConfig.from_dict takes it from vocab.size",
    **{(model, "num_poses"): "the baseline's from_dict takes it from the perception (features)"
       for model in ("HydraMDPConfig", "DiffusionDriveConfig", "IPadConfig")},
    **{(model, axis): "the baseline's from_dict takes it from features.inputs.grid"
       for model in ("DiffusionDriveConfig", "IPadConfig") for axis in ("x_range", "y_range")},
}  # fmt: skip
# Keys a YAML sets that are no dataclass field, by (node, key), and who reads them.
YAML_ONLY = {("model", "kind"): "the planner registry (flowr2a.planners) picks the planner by it"}


def yaml_node(group: Group) -> dict:
    """The group's node as its script composes it, resolved, as plain dicts and lists."""
    return _yaml_node(group.primary, group.overrides, group.node)


@functools.cache
def _yaml_node(primary: str, overrides: tuple[str, ...], node: str) -> dict:
    if primary == "config":
        cfg = composed(*overrides)
    else:
        from hydra import compose, initialize_config_dir

        with initialize_config_dir(str(CONF), version_base=None):
            cfg = compose(primary, overrides=list(overrides))
    return OmegaConf.to_container(OmegaConf.select(cfg, node), resolve=True)


def field_paths(config, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted path, owning dataclass's name, field name) of every leaf field of the dataclass instance
    `config`, nested dataclasses unfolded."""
    paths = []
    for f in dataclasses.fields(config):
        value, path = getattr(config, f.name), prefix + f.name
        if dataclasses.is_dataclass(value):
            paths += field_paths(value, path + ".")
        else:
            paths.append((path, type(config).__name__, f.name))
    return paths


def plain_form(value):
    """Dataclasses as dicts, tuples as lists: how OmegaConf gives the same content."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain_form(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {k: plain_form(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_form(v) for v in value]
    return value


def lookup(node, path: str):
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise KeyError(path)
        node = node[key]
    return node


def default_at(config, path: str):
    for key in path.split("."):
        config = getattr(config, key)
    return config


def field_cases() -> list:
    cases = []
    for group in GROUPS:
        try:
            default = group.cls()
        except (ImportError, AttributeError):  # fails this group's one case, not the collection
            cases.append(pytest.param(group, None, id=f"{group.name}:(import)"))
            continue
        known = dict(group.known_mismatches)
        for path, owner, name in field_paths(default):
            if (owner, name) not in CODE_ONLY:
                marks = [pytest.mark.xfail(strict=True, reason=known[path])] if path in known else []
                cases.append(pytest.param(group, path, id=f"{group.name}:{path}", marks=marks))
    return cases


@pytest.mark.parametrize("group, path", field_cases())
def test_yaml_sets_the_field_at_the_dataclass_default(group, path):
    config = group.cls()  # an import error of the (import) case surfaces here
    try:
        value = lookup(yaml_node(group), path)
    except KeyError:
        pytest.fail(f"{group.name}: conf/ does not set {group.node}.{path} (set it, or list it in CODE_ONLY)")
    default = plain_form(default_at(config, path))
    assert plain_form(value) == default, (
        f"{group.name}: conf/ sets {group.node}.{path}={value!r}; {group.config} defaults to {default!r}"
    )


def yaml_leaf_keys(node: dict, config, prefix: str = "") -> list[tuple[str, bool]]:
    """(dotted key, is a field of the dataclass) of the YAML node, descending into nested dataclasses only."""
    names = {f.name for f in dataclasses.fields(config)}
    keys = []
    for key, value in node.items():
        field = getattr(config, key) if key in names else None
        if isinstance(value, dict) and dataclasses.is_dataclass(field):
            keys += yaml_leaf_keys(value, field, f"{prefix}{key}.")
        else:
            keys.append((prefix + key, key in names))
    return keys


@pytest.mark.parametrize("group", [pytest.param(g, id=g.name) for g in GROUPS])
def test_every_yaml_key_is_a_field(group):
    extra = [
        key for key, is_field in yaml_leaf_keys(yaml_node(group), group.cls())
        if not is_field and (group.node, key) not in YAML_ONLY
    ]  # fmt: skip
    assert not extra, f"{group.name}: conf/ sets {extra} under {group.node}: no field of {group.config}"


def test_the_lists_of_exceptions_are_current():
    """Each CODE_ONLY entry is a field of some group's dataclass that no YAML sets, and each YAML_ONLY key
    is set: neither list can go stale silently."""
    seen = set()
    for group in GROUPS:
        node = yaml_node(group)
        for path, owner, name in field_paths(group.cls()):
            if (owner, name) in CODE_ONLY:
                seen.add((owner, name))
                with pytest.raises(KeyError):
                    lookup(node, path)
    assert seen == set(CODE_ONLY), sorted(set(CODE_ONLY) - seen)
    for node, key in YAML_ONLY:
        assert any(g.node == node and key in yaml_node(g) for g in GROUPS), (node, key)
