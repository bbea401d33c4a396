# @package _global_
# FlowR2A's mode selector, diagnosed (reports/paper/table_selector_training.md): stage-2 epochs 1 (default)
# and 3, over 40 % (default) or all of the scenes labeled online per epoch; the pick against the best of the
# same proposals. Seed 0.
# python train.py -m grid=selector_training
tracking:
  grid: selector_training
hydra:
  sweeper:
    params:
      stages.stage2_epochs: 1,3
      stages.stage2_scene_fraction: 0.4,1.0
      seed: 0
