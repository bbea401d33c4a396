# @package _global_
# Figure "inference-time objective balancing" (right): r_high ~ U[s_min, s_min + 0.05] shifted, 16
# proposals, selector pick, on the full default model (reused).
# python train.py -m grid=objective_balance
tracking:
  grid: objective_balance
sampling:
  num_proposals: 16
  s_max: ${add:${sampling.s_min},0.05}
evaluation:
  proposal_counts: [1]
hydra:
  sweeper:
    params:
      sampling.s_min: 0.75,0.8,0.85,0.9,0.95
      seed: 0,1,2
