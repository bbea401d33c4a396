"""Train and evaluate a planner on the dense action-reward dataset (the data is labeled first if missing),
tracked in the run store.

python train.py                                        # FlowR2A, the main job on the embedded default
python train.py -m reward=per_timestep sigma=0,0.02,0.05
python train.py -m grid=table4                         # a named ablation grid (conf/grid/)
python train.py model=transfuser                       # a baseline planner
python train.py trainer=gpu model=paper features=paper vocab=paper data=paper

Each run gets its own folder under `tracking.root` with its record (`run.json`). A run whose whole config
matches a finished run is skipped; one that changes only inference knobs re-evaluates the checkpoint of the
model already trained with its training fingerprint; a model whose training was cut off resumes from the
last checkpoint (`conf/config.yaml`, `tracking:`).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import hydra
import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig

from flowr2a.config_utils import from_dict, plain
from flowr2a.data.config import SamplerConfig
from flowr2a.data.pipeline import available_cores, job_from_config
from flowr2a.data.store_files import exclusive
from flowr2a.evaluation.evaluate import evaluate_planner, results_table
from flowr2a.evaluation.proposal_metrics import EvaluationConfig
from flowr2a.flow.sampler import SamplingConfig
from flowr2a.tracking import run_dirs  # noqa: F401  (registers the ${run_id:} resolver)
from flowr2a.tracking.knobs import run_fingerprint, training_fingerprint
from flowr2a.tracking.run_record import RunRecord
from flowr2a.tracking.run_store import RunStore
from flowr2a.training.datamodule import DenseRewardDataModule
from flowr2a.training.planners import check_overrides, planner_kind, planner_module
from flowr2a.training.stages import StagesConfig


def build_data(cfg: DictConfig):
    """The label job, data module and inference configs, checked before any data is labeled."""
    job, vocab = job_from_config(cfg)
    sampler = SamplerConfig.from_dict(plain(cfg, "sampler"))
    sampling = from_dict(SamplingConfig, plain(cfg, "sampling"), "sampling")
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


def fit(cfg, module, data, run_dir: Path, ckpt_path, callbacks) -> None:
    trainer = L.Trainer(
        **plain(cfg, "trainer"),
        max_epochs=module.total_epochs,
        reload_dataloaders_every_n_epochs=1,  # each epoch's loaders carry the draws of its stage
        default_root_dir=run_dir,
        logger=logger_for(cfg, run_dir),
        callbacks=[ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True), *callbacks],
    )
    trainer.fit(module, datamodule=data, ckpt_path=ckpt_path)
    if trainer.interrupted or trainer.current_epoch < module.total_epochs:
        raise RuntimeError(f"training stopped at epoch {trainer.current_epoch} of {module.total_epochs}")


def load_trained(module_class, checkpoint: Path, cfg: DictConfig):
    """A trained module with this config's inference knobs (a baseline's `model.inference_*`) applied."""
    module = module_class.load_from_checkpoint(checkpoint, map_location="cpu")
    if hasattr(module, "apply_inference_knobs"):
        module.apply_inference_knobs(plain(cfg, "model"))
    return module


def train_or_reuse(cfg, module, data, record: RunRecord, callbacks):
    """The trained module: reused from the run that trained this training fingerprint, or trained here
    (resumed from a cut-off run's last checkpoint when there is one).

    One process at a time decides and trains each model: a parallel job with the same training fingerprint
    waits on the lock, then finds the model trained and reuses it, instead of training it again or
    resuming from a checkpoint that a live run is still writing."""
    root, fp = Path(cfg.tracking.root).resolve(), record.data["training_fingerprint"]
    with exclusive(root / "locks" / f"training_{fp[:32]}.lock"):
        store = RunStore(root)  # re-read under the lock: the run that held it may have trained this model
        reusable = store.trained_checkpoint(fp) if cfg.tracking.reuse_training and not cfg.resume else None
        if reusable:
            return reuse(cfg, module, data, record, *reusable)
        unfinished = (
            store.unfinished_checkpoint(fp) if cfg.tracking.resume_unfinished and not cfg.resume else None
        )
        return train_here(cfg, module, data, record, unfinished, callbacks)


def reuse(cfg, module, data, record: RunRecord, source: dict, checkpoint: Path):
    training = {"status": "reused", "from_run": source["run_id"], "checkpoint": str(checkpoint), "done": True}
    record.update(training={**training, "seconds": 0.0})
    print(f"reusing the model of run {source['run_id']} (same training fingerprint)")
    data.setup("test")
    return load_trained(type(module), checkpoint, cfg)


def train_here(cfg, module, data, record: RunRecord, unfinished, callbacks):
    """Fit (from `resume=`, or from a cut-off run's checkpoint) and record the training. A run continued
    from a checkpoint the user gave is `continued`: its model may mix configs, so no run reuses it."""
    if cfg.resume:
        training = {"status": "continued", "from_run": None, "resumed_from": str(cfg.resume)}
    elif unfinished:
        training = {
            "status": "resumed",
            "from_run": unfinished[0]["run_id"],
            "resumed_from": str(unfinished[1]),
        }
    else:
        training = {"status": "trained", "from_run": None, "resumed_from": None}
    record.update(training={**training, "done": False})
    run_dir, start = record.path.parent, time.perf_counter()
    fit(cfg, module, data, run_dir, training["resumed_from"], callbacks)
    seconds, checkpoint = time.perf_counter() - start, str(run_dir / "checkpoints" / "last.ckpt")
    record.update(training={**training, "done": True, "seconds": seconds, "checkpoint": checkpoint})
    return module


def _remove_unrecorded(run_dir: Path) -> None:
    """Delete a run folder that holds only Hydra's files (never one with a run record)."""
    if run_dir.is_dir() and not (run_dir / "run.json").exists():
        shutil.rmtree(run_dir, ignore_errors=True)


def run_tracked(cfg: DictConfig, run_dir: Path, overrides: list[str], callbacks=()) -> dict:
    """One tracked run (train or reuse, then evaluate); returns its record. Bad input fails before the
    record is made; anything that fails after it is recorded (`failed`, with the traceback) and re-raised."""
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    L.seed_everything(int(cfg.seed), workers=True)  # the seed also draws the model's initial weights
    try:
        job, module, data, sampling, evaluation = build(cfg, overrides)
        store = RunStore(Path(cfg.tracking.root).resolve())  # reads (and checks) every record first
        fingerprints = {
            "training_fingerprint": training_fingerprint(cfg),
            "run_fingerprint": run_fingerprint(cfg),
        }
    except Exception:
        _remove_unrecorded(run_dir)  # bad input leaves nothing behind, not even Hydra's folder
        raise
    done = store.done_run(fingerprints["run_fingerprint"]) if cfg.tracking.skip_done else None
    if done:
        print(f"skipped: run {done['run_id']} already did this ({done['dir']})")
        _remove_unrecorded(run_dir)  # no second folder per skipped run
        return done
    record = RunRecord.create(run_dir, cfg, overrides, fingerprints)
    try:
        with torch.random.fork_rng():  # a run that labels its data trains exactly like one that finds it
            data.prepare_data()
        module = train_or_reuse(cfg, module, data, record, callbacks)
        start = time.perf_counter()
        metrics = evaluate_planner(
            module.model, data.datasets[evaluation.split], sampling, evaluation, job.sim, int(cfg.seed),
            data.scene_pool,
        )  # fmt: skip
        record.update(evaluation_seconds=time.perf_counter() - start)
        print(results_table(metrics, planner_kind(cfg)))
        record.finish(metrics)
    except BaseException as error:
        record.fail(error, "pruned" if type(error).__name__ == "TrialPruned" else "failed")
        raise
    finally:
        data.scene_pool.close()
    return record.data


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    hydra_cfg = HydraConfig.get()
    if cfg.tracking.grid and hydra_cfg.mode != RunMode.MULTIRUN:
        raise ValueError(
            f"grid={cfg.tracking.grid} is a multirun: python train.py -m grid={cfg.tracking.grid}"
        )
    record = run_tracked(cfg, Path(hydra_cfg.runtime.output_dir), list(hydra_cfg.overrides.task))
    return record["metrics"]["selected@all/pdms"]


if __name__ == "__main__":
    main()
