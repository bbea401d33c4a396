"""Evaluate a trained checkpoint on a split with the inference knobs of this command line (untracked: for a
tracked re-evaluation, run train.py with the same training config: it reuses the trained checkpoint).

python evaluate.py checkpoint=outputs/runs/<run>/checkpoints/last.ckpt sampling.cfg_scale=3
python evaluate.py checkpoint=<hydra_mdp run>/checkpoints/last.ckpt model=hydra_mdp evaluation.split=val \
    model.inference_weights.ep_v1=3
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from flowr2a.app.build import build_data, load_trained
from flowr2a.config_utils import plain
from flowr2a.evaluation.evaluate import evaluate_planner, results_table
from flowr2a.training.planners import PLANNER_CLASSES, planner_kind


def load_checkpoint(cfg: DictConfig):
    """The checkpoint's module (of `model.kind`) with this command line's inference knobs, refused if it was
    trained with another reward variant (FlowR2A), features or vocabulary."""
    if not cfg.checkpoint:
        raise ValueError("checkpoint=<path to a .ckpt> is required")
    path = Path(hydra.utils.to_absolute_path(cfg.checkpoint))
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    kind = planner_kind(cfg)
    module = load_trained(PLANNER_CLASSES[kind], path, cfg)
    for key in ("reward", "features", "vocab") if kind == "flowr2a" else ("features", "vocab"):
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
    print(results_table(metrics, planner_kind(cfg)))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    record = {"config": OmegaConf.to_container(cfg, resolve=True), "metrics": metrics}
    (run_dir / "metrics.json").write_text(json.dumps(record, indent=2))
    return metrics["selected@all/pdms"]


if __name__ == "__main__":
    main()
