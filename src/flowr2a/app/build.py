"""Every object a run needs, built and checked from a composed config before any data is labeled."""

from __future__ import annotations

import importlib.util
from contextlib import contextmanager
from pathlib import Path

import lightning as L
import torch
from hydra.utils import to_absolute_path
from omegaconf import DictConfig, OmegaConf

from flowr2a.config_utils import check_finite, finite_number, from_dict, plain, whole_number
from flowr2a.data.config import PairDrawsConfig
from flowr2a.data.pipeline import available_cores, job_from_config
from flowr2a.evaluation.proposal_metrics import EvaluationConfig
from flowr2a.models.reward_encoder import RewardVariant
from flowr2a.models.sampling_config import SamplingConfig
from flowr2a.planners import REGISTRY
from flowr2a.tracking import run_dirs  # noqa: F401  (the resolvers configs use: ${add:...} of some grids)
from flowr2a.tracking.test_split_move import config_of_now
from flowr2a.training.datamodule import DenseRewardDataModule
from flowr2a.training.planners import check_overrides, load_planner, planner_kind, planner_module
from flowr2a.training.stages import StagesConfig

RUN_NUMBERS = {  # top-level knobs: (key, whole number?, null allowed?, lowest allowed)
    "seed": (True, False, 0), "batch_size": (True, False, 1), "num_workers": (True, False, 0),
    "threads": (True, True, 1), "label_workers": (True, True, 1), "sigma": (False, False, 0.0),
}  # fmt: skip


def check_run_knobs(cfg: DictConfig) -> None:
    """Every number of the config finite, and the top-level knobs whole numbers in range, naming the key:
    before any run folder, record or data exists."""
    check_finite(OmegaConf.to_container(cfg, resolve=True))
    for key, (whole, nullable, lowest) in RUN_NUMBERS.items():
        value = cfg.get(key)
        if value is None and nullable:
            continue
        value = whole_number(key, value) if whole else finite_number(key, value)
        if value < lowest:
            raise ValueError(f"{key}={value} must be >= {lowest:g}" + (" (or null)" if nullable else ""))


def build_data(cfg: DictConfig):
    """The label job, data module and inference configs, checked before any data is labeled. A stored
    record's config from before the test split left `data` is read as it is written now."""
    cfg = config_of_now(cfg)
    check_run_knobs(cfg)
    job, vocab = job_from_config(cfg)  # evaluation.test_scenes: whole logs of world.log.frames_per_log
    pair_draws = PairDrawsConfig.from_dict(plain(cfg, "pair_draws"))
    sampling = from_dict(SamplingConfig, plain(cfg, "sampling"), "sampling")
    if planner_kind(cfg) == "flowr2a":  # r_high must ask each guided reward for a declared target
        RewardVariant.from_dict(plain(cfg, "reward")).check_guided(sampling.guided_rewards)
    evaluation = from_dict(EvaluationConfig, plain(cfg, "evaluation"), "evaluation")
    too_many = [k for k in evaluation.proposal_counts if k > sampling.num_proposals]
    if planner_kind(cfg) == "flowr2a" and too_many:
        raise ValueError(
            f"evaluation.proposal_counts={list(evaluation.proposal_counts)}: {too_many} exceed "
            f"sampling.num_proposals={sampling.num_proposals} (the pick among the first k needs k <= N)"
        )
    stages = from_dict(StagesConfig, plain(cfg, "stages"), "stages")
    label_workers = available_cores() if cfg.label_workers is None else int(cfg.label_workers)
    data = DenseRewardDataModule(
        job, vocab, pair_draws, int(cfg.batch_size), int(cfg.num_workers), label_workers, stages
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
    check_logger(cfg)
    job, data, sampling, evaluation = build_data(cfg)
    return job, planner_module(cfg), data, sampling, evaluation


# kind -> (the module it needs, the extra of pyproject.toml that installs it)
LOGGERS = {"csv": (None, None), "tensorboard": ("tensorboard", "tensorboard"), "mlflow": ("mlflow", "ui")}


def check_logger(cfg: DictConfig) -> None:
    """A logger kind we know whose library is installed, before any data is labeled."""
    kind = cfg.logger.get("kind")
    if kind not in LOGGERS:
        raise ValueError(f"logger.kind={kind!r}; allowed: {', '.join(map(repr, LOGGERS))}")
    module, extra = LOGGERS[kind]
    if module and importlib.util.find_spec(module) is None:
        raise ValueError(f'logger={kind} needs {module}: pip install -e ".[{extra}]"')


def logger_for(cfg: DictConfig, run_dir: Path):
    """The run's Lightning logger(s). logger=mlflow keeps the CSV log in the run folder beside it (the run
    folder stays complete without MLflow; the export draws its curves from it)."""
    check_logger(cfg)
    if cfg.logger.kind == "tensorboard":
        return L.pytorch.loggers.TensorBoardLogger(run_dir, name="logs")
    csv = L.pytorch.loggers.CSVLogger(run_dir, name="logs")
    if cfg.logger.kind == "mlflow":
        from flowr2a.tracking.mlflow_logger import mlflow_logger

        live = mlflow_logger(cfg, run_dir)  # None when MLflow cannot be reached: the CSV log alone
        return [csv, live] if live else csv
    return csv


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


def load_trained(checkpoint: Path, cfg: DictConfig):
    """The trained module of this config's planner (`model.kind`) with its inference knobs (a baseline's
    `model.inference_*`)."""
    module = load_planner(planner_kind(cfg), checkpoint)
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
    check_readable(path)
    try:
        module = load_trained(path, cfg)
    except TypeError as error:  # the saved hyper-parameters are another planner class's arguments
        raise ValueError(
            f"checkpoint {path} does not hold a {kind} planner ({error}); pass the model= it was trained "
            f"with (kinds: {sorted(REGISTRY)}; FlowR2A is model=default)"
        ) from None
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


def check_readable(path: Path) -> None:
    """A clear error for a file that is not a planner checkpoint of ours (empty, truncated, random bytes,
    another program's), before Lightning's own messages (torch's weights_only advice, EOFError)."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch's unpickling and zip errors differ by the kind of damage
        raise ValueError(
            f"checkpoint {path} cannot be read as a Lightning checkpoint (torch.load: {type(error).__name__}); "
            "give the last.ckpt of a run that finished training"
        ) from None
    hparams = checkpoint.get("hyper_parameters") if isinstance(checkpoint, dict) else None
    if (
        not isinstance(hparams, dict)
        or not isinstance(hparams.get("model"), dict)
        or "state_dict" not in checkpoint
    ):
        raise ValueError(
            f"checkpoint {path} holds no planner (hyper_parameters.model and state_dict): not one of ours"
        )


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
