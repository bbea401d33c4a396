"""Evaluate a trained FlowR2A checkpoint on a split with the inference knobs of this command line.

python evaluate.py checkpoint=outputs/train/<run>/checkpoints/last.ckpt sampling.cfg_scale=3
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from flowr2a.evaluation.evaluate import evaluate_planner, results_table
from flowr2a.training.flowr2a_module import FlowR2AModule
from train import build_data, plain


def load_checkpoint(cfg: DictConfig) -> FlowR2AModule:
    """The checkpoint's module, refused if it was trained with another reward variant, features or vocabulary."""
    if not cfg.checkpoint:
        raise ValueError("checkpoint=<path to a .ckpt> is required")
    path = Path(hydra.utils.to_absolute_path(cfg.checkpoint))
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    module = FlowR2AModule.load_from_checkpoint(path, map_location="cpu")
    for key in ("reward", "features", "vocab"):
        trained, given = module.hparams[key], plain(cfg, key)
        if trained != given:
            raise ValueError(
                f"checkpoint {path} was trained with {key}={_short(trained)}, this command gives "
                f"{key}={_short(given)}; pass the checkpoint's {key} config"
            )
    return module


def _short(node: dict) -> str:
    return repr(node.get("name", node))[:120]


@hydra.main(version_base=None, config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> float:
    job, data, sampling, evaluation = build_data(cfg)
    module = load_checkpoint(cfg)
    data.prepare_data()
    data.setup("test")
    metrics = evaluate_planner(
        module.model, data.datasets[evaluation.split], sampling, evaluation, job.sim, int(cfg.seed),
        data.scene_pool,
    )  # fmt: skip
    data.scene_pool.close()
    print(results_table(metrics))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    record = {"config": OmegaConf.to_container(cfg, resolve=True), "metrics": metrics}
    (run_dir / "metrics.json").write_text(json.dumps(record, indent=2))
    return metrics["selected@all/pdms"]


if __name__ == "__main__":
    main()
