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

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from flowr2a.app.build import build, build_data, load_trained, logger_for  # noqa: F401  (the scripts' API)
from flowr2a.app.tracked_run import run_tracked
from flowr2a.config_renames import exit_if_renamed
from flowr2a.tracking import run_dirs  # noqa: F401  (registers the ${run_id:} resolver)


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
    exit_if_renamed()  # before Hydra parses the command line
    main()
