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

from flowr2a.app.build import build_data, labeled_splits, load_checkpoint
from flowr2a.config_renames import exit_if_renamed
from flowr2a.evaluation.evaluate import evaluate_planner, results_table
from flowr2a.training.planners import planner_kind


@hydra.main(version_base=None, config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> float:
    job, data, sampling, evaluation = build_data(cfg)
    module = load_checkpoint(cfg)
    with labeled_splits(data):
        metrics = evaluate_planner(
            module.model, data.datasets[evaluation.split], sampling, evaluation, job.sim, int(cfg.seed),
            data.scene_pool,
        )  # fmt: skip
    print(results_table(metrics, planner_kind(cfg)))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    record = {"config": OmegaConf.to_container(cfg, resolve=True), "metrics": metrics}
    (run_dir / "metrics.json").write_text(json.dumps(record, indent=2))
    return metrics["selected@all/pdms"]


if __name__ == "__main__":
    exit_if_renamed()  # before Hydra parses the command line
    main()
