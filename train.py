"""Train and evaluate FlowR2A on the dense action-reward dataset (the data is labeled first if missing).

python train.py                                        # the main job on the embedded default
python train.py -m reward=per_timestep sigma=0,0.02,0.05
python train.py trainer=gpu model=paper features=paper vocab=paper data=paper
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf

from flowr2a.config_utils import from_dict
from flowr2a.data.config import SamplerConfig
from flowr2a.data.pipeline import available_cores, job_from_config
from flowr2a.evaluation.evaluate import evaluate_planner, results_table
from flowr2a.evaluation.proposal_metrics import EvaluationConfig
from flowr2a.flow.sampler import SamplingConfig
from flowr2a.training.datamodule import DenseRewardDataModule
from flowr2a.training.flowr2a_module import FlowR2AModule
from flowr2a.training.stages import StagesConfig


def plain(cfg: DictConfig, key: str):
    return OmegaConf.to_container(cfg[key], resolve=True)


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


def build(cfg: DictConfig):
    """Every config checked and every object built before any data is labeled or any step is taken."""
    if "max_epochs" in cfg.trainer:
        raise ValueError(
            f"trainer.max_epochs={cfg.trainer.max_epochs}: the epochs are stages.stage1_epochs and "
            "stages.stage2_epochs (the Trainer runs their sum)"
        )
    job, data, sampling, evaluation = build_data(cfg)
    module = FlowR2AModule(
        **{key: plain(cfg, key) for key in ("model", "reward", "features", "vocab", "losses", "optim")},
        sigma=float(cfg.sigma),
        stages=plain(cfg, "stages"),
        sampling=plain(cfg, "sampling"),
    )
    return job, module, data, sampling, evaluation


def logger_for(cfg: DictConfig, run_dir: Path):
    kind = cfg.logger.kind
    if kind == "csv":
        return L.pytorch.loggers.CSVLogger(run_dir, name="logs")
    if kind == "tensorboard":
        return L.pytorch.loggers.TensorBoardLogger(run_dir, name="logs")
    raise ValueError(f"logger.kind={kind!r}; allowed: 'csv', 'tensorboard'")


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    L.seed_everything(int(cfg.seed), workers=True)  # the seed also draws the model's initial weights
    job, module, data, sampling, evaluation = build(cfg)
    with torch.random.fork_rng():  # a run that labels its data trains exactly like one that finds it
        data.prepare_data()
    trainer = L.Trainer(
        **plain(cfg, "trainer"),
        max_epochs=module.stages.total_epochs,
        reload_dataloaders_every_n_epochs=1,  # each epoch's loaders carry the draws of its stage
        default_root_dir=run_dir,
        logger=logger_for(cfg, run_dir),
        callbacks=[ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True)],
    )
    trainer.fit(module, datamodule=data, ckpt_path=cfg.resume)
    metrics = evaluate_planner(
        module.model, data.datasets[evaluation.split], sampling, evaluation, job.sim, int(cfg.seed),
        data.scene_pool,
    )
    data.scene_pool.close()
    table = results_table(metrics)
    print(table)
    record = {"config": OmegaConf.to_container(cfg, resolve=True), "metrics": metrics}
    (run_dir / "metrics.json").write_text(json.dumps(record, indent=2))
    return metrics["selected@all/pdms"]


if __name__ == "__main__":
    main()
