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
  loss_min_denominator: 0.05  # the flow loss's 1 - t clip of the explained-loss figure, fixed across models
  others: r_high  # the other rewards meanwhile: r_high (the guided subset at its targets) or alone (all null)
  continuous: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]  # requested scores (pdm_score, ep_safe)
  arrays:  # requested arrays as the simulator labels them; null: no event
    ttc_time: {profile: contact, values: [0.5, 1.0, 2.0, 3.0, null]}  # s of a first contact (counting down to 0)
    ego_area: {profile: flagged_from, values: [1.0, 2.0, 3.0, null]}  # s from which every flag is set
report:
  dir: reports/conditioning
  name: null  # the report's file name; null: the reward variant's name
hydra:
  run:
    dir: outputs/conditioning/${now:%Y-%m-%d_%H-%M-%S_%f}
