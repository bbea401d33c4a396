"""Every array the dataset stores for one scene: model inputs (from the AgentInput) and targets (from the Scene).

`conf/features/*.yaml` holds the same fields; `FeatureConfig.from_dict` builds one from a Hydra node. A store
preallocates its arrays from `feature_specs(cfg)`; `build_features` returns exactly those names, shapes and
dtypes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flowr2a.config_utils import from_dict
from flowr2a.data.agent_input import agent_input
from flowr2a.data.sensor_input import InputConfig, build_inputs, input_specs
from flowr2a.data.targets import TargetConfig, build_targets, target_specs
from flowr2a.world.scene import Scene


@dataclass(frozen=True)
class FeatureConfig:
    inputs: InputConfig = field(default_factory=InputConfig)
    targets: TargetConfig = field(default_factory=TargetConfig)

    @classmethod
    def from_dict(cls, data: dict | None) -> FeatureConfig:
        """Build from a plain (Hydra) mapping; unknown keys and bad values are errors that name them."""
        return from_dict(cls, data, "features")


def feature_specs(cfg: FeatureConfig) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Name -> (shape, dtype) of every array `build_features` returns."""
    return {**input_specs(cfg.inputs), **target_specs(cfg.targets)}


def build_features(scene: Scene, cfg: FeatureConfig) -> dict[str, np.ndarray]:
    """Inputs (bev_input, ego_status, command) and targets (bev_semantic, agent_boxes, agent_valid,
    human_poses) of one scene."""
    inputs = build_inputs(agent_input(scene), cfg.inputs)  # sees only what a planner may see
    targets = build_targets(scene, cfg.targets)  # ground truth
    return {**inputs, **targets}
