# @package _global_
# Table 4a: reward condition granularity, the per_timestep variant (sigma 0.05).
defaults:
  - override /reward: per_timestep
sigma: 0.05
tracking:
  cell: reward_per_timestep
