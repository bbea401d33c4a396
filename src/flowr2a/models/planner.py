"""The planner contract: what the evaluation, the latency breakdown, stage 2 and the reports ask of a
planner's plain-torch model (FlowR2A and every baseline in `flowr2a.models`), whatever it does inside.

A planner perceives a batch once (`encode_scene`), proposes N trajectories with one score each
(`propose`; the selected plan is the highest-scored proposal, as NAVSIM evaluates a submission) and names the
steps of planning one scene for the latency table (`timed_plan`). `sampling` is the inference config of the
command line: FlowR2A reads all of it (`SamplingConfig`); a baseline reads only `num_proposals` where it
ranks a set (Hydra-MDP's top N), and its own inference knobs are `model.*` keys set on the loaded module
(`PlannerModule.apply_inference_knobs`; which keys, the registry says: `flowr2a.planners`).

A baseline's model also carries what training it needs (`BaselinePlanner`): its construction from the
config, its planner losses, the data it takes and its inference knobs, so that one generic LightningModule
(`flowr2a.training.baseline_module.BaselineModule`) trains every baseline and a new one is one model file.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import torch
from torch import Tensor, nn

from flowr2a.data.features import FeatureConfig
from flowr2a.models.perception import SceneFeatures

# `step(name, fn)` runs fn() as the planning step `name` and returns its result (latency.py times it).
Step = Callable[[str, Callable[[], object]], object]


@runtime_checkable
class Planner(Protocol):
    def encode_scene(self, batch: dict[str, Tensor]) -> SceneFeatures:
        """The batch's perception (B scenes), with the imitation anchor `anchor` (B, 8, 3)."""
        ...

    def propose(
        self, features: SceneFeatures, sampling, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Proposals (B, N, 8, 3) in the ego frame and their scores (B, N), higher is better; `generator`
        seeds whatever is random."""
        ...

    def timed_plan(self, batch: dict[str, Tensor], sampling, step: Step) -> None:
        """Plan the batch, each component run through `step(name, fn)`."""
        ...


class BaselinePlanner(nn.Module):
    """A baseline's plain-torch model as the generic `BaselineModule` trains it; hooks a planner does not
    need keep these defaults. It also implements `Planner`: `propose` is its own; `encode_scene` runs its
    `perception` encoder and `timed_plan` times that, then `propose` as the step named `PLAN_STEP`."""

    PLAN_STEP = "planning"  # the latency table's name for what `propose` does (each baseline names its own)
    perception: nn.Module  # flowr2a.models.perception.PerceptionEncoder

    def encode_scene(self, batch: dict[str, Tensor]) -> SceneFeatures:
        return self.perception(batch["input/bev_input"], batch["input/ego_status"], batch["input/command"])

    @torch.no_grad()
    def timed_plan(self, batch: dict[str, Tensor], sampling, step: Step) -> None:
        """The planning steps, each run through `step(name, fn)` (latency.py times them)."""
        features = step("perception", lambda: self.encode_scene(batch))
        step(self.PLAN_STEP, lambda: self.propose(features, sampling))

    @classmethod
    def from_config(cls, model: dict, features: FeatureConfig, vocab: dict) -> BaselinePlanner:
        """From its `model` config node (without `kind`), the features and the vocabulary config."""
        raise NotImplementedError

    def planner_losses(
        self, features: SceneFeatures, batch: dict[str, Tensor], split: str, online
    ) -> dict[str, Tensor]:
        """Its own loss terms on a batch of `split`, with their weighted sum under `total`. `online`
        labels its proposals (`flowr2a.training.online_labels.OnlineLabeler`; None without a data module)."""
        raise NotImplementedError

    def take_data(self, data, fit: bool) -> None:
        """Take what the model needs from the set-up DenseRewardDataModule `data`; `fit`: before training."""

    def apply_inference_knobs(self, model: dict) -> None:
        """Take the inference-only keys of a `model` config node into the model: only those present of its
        registry entry's `inference_keys` (BaselineModule picks them)."""
