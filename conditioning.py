"""Conditioning fidelity of a trained FlowR2A: does the decoder follow its reward condition?

python conditioning.py checkpoint=outputs/runs/<run>/checkpoints/last.ckpt
python conditioning.py checkpoint=<run>/checkpoints/last.ckpt reward=score_only report.name=score_only_cfg1 \
    sampling.cfg_scale=1

For each reward of the variant and each requested value (conf/conditioning.yaml), the proposals are sampled
with that reward asked for the value and the other guided rewards at r_high, simulated by our scorer, and
the value they achieve is compared with the one requested: `reports/conditioning/<name>.md` (slope and R²
per reward), `.png` (calibration curves) and `.npz` (the per-scene records). A report is not replaced by
one of fewer scenes.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.utils import to_absolute_path
from omegaconf import DictConfig

from flowr2a.app.build import build_data, labeled_splits, load_checkpoint
from flowr2a.config_renames import exit_if_renamed
from flowr2a.config_utils import from_dict, plain
from flowr2a.evaluation.conditioning import ConditioningConfig, measure_fidelity
from flowr2a.portable_paths import portable
from flowr2a.reports.conditioning import scenes_in, write_report
from flowr2a.training.planners import planner_kind


@hydra.main(version_base=None, config_path="conf", config_name="conditioning")
def main(cfg: DictConfig) -> None:
    if planner_kind(cfg) != "flowr2a":
        raise ValueError(f"model.kind={planner_kind(cfg)}: conditioning fidelity needs a FlowR2A checkpoint")
    conditioning = from_dict(ConditioningConfig, plain(cfg, "conditioning"), "conditioning")
    job, data, sampling, _ = build_data(cfg)
    module = load_checkpoint(cfg)
    conditioning.swept(module.variant)  # bad reward names fail before any work
    name = cfg.report.name or module.variant.name
    directory = Path(to_absolute_path(cfg.report.dir))
    existing = scenes_in(directory / f"{name}.npz")
    if existing > conditioning.num_scenes:
        raise ValueError(
            f"{directory / name}.* holds {existing} scenes; conditioning.num_scenes={conditioning.num_scenes} "
            "would replace it with fewer: give another report.name or at least as many scenes"
        )
    with labeled_splits(data):
        records = measure_fidelity(
            module.model, data.datasets[conditioning.split], conditioning, sampling, job.sim, int(cfg.seed),
            data.scene_pool,
        )  # fmt: skip
    about = (f"checkpoint {portable(str(cfg.checkpoint))}; CFG scale {sampling.cfg_scale:g}, K = {sampling.num_steps}; the other "
             f"rewards {'at r_high' if conditioning.others == 'r_high' else 'null (the swept reward alone)'}")  # fmt: skip
    for path in write_report(records, directory, name, about):
        print(path)


if __name__ == "__main__":
    exit_if_renamed()  # before Hydra parses the command line
    main()
