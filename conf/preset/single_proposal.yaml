# @package _global_
# The settings every single-proposal grid shares (included by table4, reward_target, cfg).
# One proposal per scene, default r_high and t_init ranges (paper App., "Per-Experiment Sampling Settings").
# Stage 2 trains only the mode selector, which a single proposal never consults: these models skip it (the
# proposals, and so every number of these grids, are the same with or without it), which makes each
# training ~25 % cheaper. They form their own training fingerprints, shared by the grids that include this.
stages:
  stage2_epochs: 0
sampling:
  num_proposals: 1
evaluation:
  proposal_counts: [1]
  latency_scenes: 0
