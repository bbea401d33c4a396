"""A tracked run: bad input refused before its record exists, then train (or reuse, or resume) and evaluate,
every outcome recorded in its run.json.

A run whose whole config matches a finished run is skipped; one that changes only inference knobs
re-evaluates the checkpoint of the model already trained with its training fingerprint; a model whose
training was cut off resumes from the last checkpoint (`conf/config.yaml`, `tracking:`).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig

from flowr2a.app.build import build, check_readable, check_run_knobs, load_trained, logger_for
from flowr2a.config_utils import plain
from flowr2a.evaluation.evaluate import EvaluationPoint, evaluate_points, results_table
from flowr2a.file_io import exclusive
from flowr2a.tracking.knobs import fingerprints_of
from flowr2a.tracking.run_record import RunRecord
from flowr2a.tracking.run_store import RunStore
from flowr2a.training.planners import planner_kind
from flowr2a.training.random_state import RandomState


def fit(cfg, module, data, run_dir: Path, ckpt_path, callbacks) -> None:
    trainer = L.Trainer(
        **plain(cfg, "trainer"),
        max_epochs=module.total_epochs,
        reload_dataloaders_every_n_epochs=1,  # each epoch's loaders carry the draws of its stage
        default_root_dir=run_dir,
        logger=logger_for(cfg, run_dir),
        # RandomState first: its state must be the generators' as they stand when the checkpoint is written.
        callbacks=[
            RandomState(),
            ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True),
            *callbacks,
        ],
    )
    trainer.fit(module, datamodule=data, ckpt_path=ckpt_path)
    if trainer.interrupted or trainer.current_epoch < module.total_epochs:
        raise RuntimeError(f"training stopped at epoch {trainer.current_epoch} of {module.total_epochs}")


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
            return reuse(cfg, data, record, *reusable)
        unfinished = (
            store.unfinished_checkpoint(fp) if cfg.tracking.resume_unfinished and not cfg.resume else None
        )
        return train_here(cfg, module, data, record, unfinished and resumable(*unfinished), callbacks)


def resumable(source: dict, last: Path) -> tuple[dict, Path] | None:
    """A cut-off run's newest checkpoint that can be read: its last.ckpt, else the newest epoch checkpoint
    beside it; None (train from the start) when none can. Each one passed over is named."""
    epochs = sorted((p for p in last.parent.glob("*.ckpt") if p != last), key=lambda p: p.stat().st_mtime)
    for checkpoint in [last, *reversed(epochs)]:
        try:
            check_readable(checkpoint)
            return source, checkpoint
        except ValueError as error:
            print(f"not resuming from {checkpoint}: {error}")
    print(f"run {source['run_id']} left no readable checkpoint: training from the start")
    return None


def reuse(cfg, data, record: RunRecord, source: dict, checkpoint: Path):
    training = {"status": "reused", "from_run": source["run_id"], "checkpoint": str(checkpoint), "done": True}
    record.update(training={**training, "seconds": 0.0})
    print(f"reusing the model of run {source['run_id']} (same training fingerprint)")
    data.setup("test")
    return load_trained(checkpoint, cfg)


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


def remove_unrecorded(run_dir: Path) -> None:
    """Delete a run folder that holds only Hydra's files (never one with a run record)."""
    if run_dir.is_dir() and not (run_dir / "run.json").exists():
        shutil.rmtree(run_dir, ignore_errors=True)


def run_tracked(cfg: DictConfig, run_dir: Path, overrides: list[str], callbacks=()) -> dict:
    """One tracked run (train or reuse, then evaluate); returns its record. Bad input fails before the
    record is made; anything that fails after it is recorded (`failed`, with the traceback) and re-raised."""
    try:
        check_run_knobs(cfg)  # seed and threads are used before the objects are built
        if cfg.threads:
            torch.set_num_threads(int(cfg.threads))
        L.seed_everything(int(cfg.seed), workers=True)  # the seed also draws the model's initial weights
        job, module, data, sampling, evaluation = build(cfg, overrides)
        store = RunStore(Path(cfg.tracking.root).resolve())  # reads (and checks) every record first
        run_fingerprints = fingerprints_of(cfg)
    except Exception:
        remove_unrecorded(run_dir)  # bad input leaves nothing behind, not even Hydra's folder
        raise
    done = store.done_run(run_fingerprints["run_fingerprint"]) if cfg.tracking.skip_done else None
    if done:
        print(f"skipped: run {done['run_id']} already did this ({done['dir']})")
        remove_unrecorded(run_dir)  # no second folder per skipped run
        return done
    for run_id in store.mark_dead():
        print(f"run {run_id} had died (killed, or its machine lost): recorded as failed")
    record = RunRecord.create(run_dir, cfg, overrides, run_fingerprints)
    record.start_heartbeat()
    try:
        with torch.random.fork_rng():  # a run that labels its data trains exactly like one that finds it
            data.prepare_data()
        module = train_or_reuse(cfg, module, data, record, callbacks)
        start = time.perf_counter()
        point = EvaluationPoint(sampling, evaluation)
        evaluate_points(
            module.model, data.datasets[evaluation.split], [point], job.sim, int(cfg.seed), data.scene_pool
        )
        record.update(evaluation_seconds=time.perf_counter() - start)
        print(results_table(point.metrics, planner_kind(cfg)))
        record.finish(point.metrics, point.scene_metrics)
    except BaseException as error:
        record.fail(error, "pruned" if type(error).__name__ == "TrialPruned" else "failed")
        raise
    finally:
        data.scene_pool.close()
        if cfg.logger.kind == "mlflow":
            from flowr2a.tracking.mlflow_logger import mirror_run

            mirror_run(cfg, run_dir)
    return record.data
