# python conditioning.py checkpoint=<run>/checkpoints/last.ckpt [reward=<the checkpoint's variant>] ...
# Conditioning fidelity of a trained FlowR2A: for each reward, requested value versus the value its sampled
# proposals achieve in our simulator, the other guided rewards held at r_high (their targets). The reward
# variant, features and vocabulary must be the checkpoint's (given as for train.py).
defaults:
  - config
  - _self_
checkpoint: null
conditioning:
  split: test
  num_scenes: 200  # the first scenes of the split
  batch_size: 8
  proposals: 4  # per scene, requested value and t_init
  t_init: [0.0, 0.7]  # 0: from pure noise, the condition alone; 0.7: anchored, as inference samples
  rewards: []  # the rewards swept; empty: every reward of the variant
  continuous: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]  # requested scores (pdm_score, ep_safe)
  arrays:  # requested constants, every entry, in each array's units
    ttc_time: [0.0, 0.3, 0.6, 0.9, 1.2, 1.5]  # s; 0: a TTC event at every step, 1.5: none
    ego_area: [0.0, 1.0]  # flags; 1: off the drivable area and against traffic at every step
report:
  dir: reports/conditioning
  name: null  # the report's file name; null: the reward variant's name
hydra:
  run:
    dir: outputs/conditioning/${now:%Y-%m-%d_%H-%M-%S_%f}
