# @package _global_
# Table 4b: reward noise augmentation, sigma = 0 (per-timestep rewards).
defaults:
  - override /reward: per_timestep
sigma: 0.0
tracking:
  cell: sigma_0
