# @package _global_
# Figure "sampling space" (left): the r_high range [s_min, 1] x the t_init range [t_min, 0.9], 10 proposals,
# selector pick, on the full default model (reused for every cell).
# python train.py -m grid=sampling_space
tracking:
  grid: sampling_space
sampling:
  num_proposals: 10
  s_max: 1.0
  t_max: 0.9
evaluation:
  proposal_counts: [1]
hydra:
  sweeper:
    params:
      sampling.s_min: 0.5,0.7,0.9
      sampling.t_min: 0.3,0.5,0.7,0.9
      seed: 0,1,2
