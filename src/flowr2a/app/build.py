"""Every object a run needs, built and checked from a composed config before any data is labeled."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import lightning as L
from hydra.utils import to_absolute_path
from omegaconf import DictConfig

from flowr2a.config_utils import from_dict, plain
from flowr2a.data.config import SamplerConfig
from flowr2a.data.pipeline import available_cores, job_from_config
from flowr2a.evaluation.proposal_metrics import EvaluationConfig
from flowr2a.flow.sampler import SamplingConfig
from flowr2a.models.reward_encoder import RewardVariant
from flowr2a.training.datamodule import DenseRewardDataModule
from flowr2a.training.planners import PLANNER_CLASSES, check_overrides, planner_kind, planner_module
from flowr2a.training.stages import StagesConfig


def build_data(cfg: DictConfig):
    """The label job, data module and inference configs, checked before any data is labeled."""
    job, vocab = job_from_config(cfg)
    sampler = SamplerConfig.from_dict(plain(cfg, "sampler"))
    sampling = from_dict(SamplingConfig, plain(cfg, "sampling"), "sampling")
    if planner_kind(cfg) == "flowr2a":  # r_high must ask each guided reward for a declared target
        RewardVariant.from_dict(plain(cfg, "reward")).check_guided(sampling.guided_rewards)
    evaluation = from_dict(EvaluationConfig, plain(cfg, "evaluation"), "evaluation")
    stages = from_dict(StagesConfig, plain(cfg, "stages"), "stages")
    label_workers = available_cores() if cfg.label_workers is None else int(cfg.label_workers)
    data = DenseRewardDataModule(
        job, vocab, sampler, int(cfg.batch_size), int(cfg.num_workers), label_workers, stages
    )
    return job, data, sampling, evaluation


def build(cfg: DictConfig, overrides: list[str] = ()):
    """Every config checked and every object built before any data is labeled or any step is taken."""
    if "max_epochs" in cfg.trainer:
        raise ValueError(
            f"trainer.max_epochs={cfg.trainer.max_epochs}: the epochs are stages.stage1_epochs and "
            "stages.stage2_epochs (the Trainer runs their sum)"
        )
    check_overrides(planner_kind(cfg), list(overrides))
    job, data, sampling, evaluation = build_data(cfg)
    return job, planner_module(cfg), data, sampling, evaluation


def logger_for(cfg: DictConfig, run_dir: Path):
    kind = cfg.logger.kind
    if kind == "csv":
        return L.pytorch.loggers.CSVLogger(run_dir, name="logs")
    if kind == "tensorboard":
        return L.pytorch.loggers.TensorBoardLogger(run_dir, name="logs")
    raise ValueError(f"logger.kind={kind!r}; allowed: 'csv', 'tensorboard'")


@contextmanager
def labeled_splits(data: DenseRewardDataModule):
    """The data module with every split labeled (labeling what is missing) and open; its scoring pool is
    closed on the way out, whatever happens inside."""
    data.prepare_data()
    data.setup("test")
    try:
        yield data
    finally:
        data.scene_pool.close()


def load_trained(module_class, checkpoint: Path, cfg: DictConfig):
    """A trained module with this config's inference knobs (a baseline's `model.inference_*`) applied."""
    module = module_class.load_from_checkpoint(checkpoint, map_location="cpu")
    if hasattr(module, "apply_inference_knobs"):
        module.apply_inference_knobs(plain(cfg, "model"))
    return module


def load_checkpoint(cfg: DictConfig):
    """The checkpoint's module (of `model.kind`) with this command line's inference knobs, refused if it was
    trained with another reward variant (FlowR2A), features or vocabulary."""
    if not cfg.checkpoint:
        raise ValueError("checkpoint=<path to a .ckpt> is required")
    path = Path(to_absolute_path(cfg.checkpoint))
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    kind = planner_kind(cfg)
    module = load_trained(PLANNER_CLASSES[kind], path, cfg)
    for key in ("reward", "features", "vocab") if kind == "flowr2a" else ("features", "vocab"):
        trained, given = module.hparams[key], plain(cfg, key)
        if trained != given:
            where, was, now = _first_difference(trained, given, key)
            raise ValueError(
                f"checkpoint {path} was trained with {key}={_short(trained)}, this command gives "
                f"{key}={_short(given)} ({where}: {was!r} in the checkpoint, {now!r} here); pass the "
                f"checkpoint's {key} config"
            )
    return module


def _short(node: dict) -> str:
    return repr(node.get("name", node))[:120]


def _first_difference(a, b, path: str):
    """The first dotted path where two plain configs differ, and the value each holds there."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{path}.{k}")
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return _first_difference(x, y, f"{path}.{i}")
    return path, a, b
