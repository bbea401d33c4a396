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


def plain(cfg: DictConfig, key: str):
    return OmegaConf.to_container(cfg[key], resolve=True)


def build(cfg: DictConfig):
    """Every config checked and every object built before any data is labeled or any step is taken."""
    job, vocab = job_from_config(cfg)
    sampler = SamplerConfig.from_dict(plain(cfg, "sampler"))
    sampling = from_dict(SamplingConfig, plain(cfg, "sampling"), "sampling")
    evaluation = EvaluationConfig(proposal_counts=tuple(cfg.evaluation.proposal_counts))
    module = FlowR2AModule(
        model=plain(cfg, "model"),
        reward=plain(cfg, "reward"),
        features=plain(cfg, "features"),
        sigma=float(cfg.sigma),
        losses=plain(cfg, "losses"),
        optim=plain(cfg, "optim"),
    )
    label_workers = available_cores() if cfg.label_workers is None else int(cfg.label_workers)
    data = DenseRewardDataModule(
        job, vocab, sampler, int(cfg.batch_size), int(cfg.num_workers), label_workers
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
    job, module, data, sampling, evaluation = build(cfg)
    L.seed_everything(int(cfg.seed), workers=True)
    trainer = L.Trainer(
        **plain(cfg, "trainer"),
        default_root_dir=run_dir,
        logger=logger_for(cfg, run_dir),
        callbacks=[ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True)],
    )
    trainer.fit(module, datamodule=data, ckpt_path=cfg.resume)
    split = data.datasets[cfg.evaluation.split]
    metrics = evaluate_planner(
        module.model, split, sampling, evaluation, job.sim, int(cfg.evaluation.batch_size), int(cfg.seed)
    )
    table = results_table(metrics)
    print(table)
    record = {"config": OmegaConf.to_container(cfg, resolve=True), "metrics": metrics}
    (run_dir / "metrics.json").write_text(json.dumps(record, indent=2))
    return metrics["selected@all/pdms"]


if __name__ == "__main__":
    main()
