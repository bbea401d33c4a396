# @package _global_
# Table 4a: reward condition granularity, the score_only variant (sigma 0.05).
defaults:
  - override /reward: score_only
sigma: 0.05
tracking:
  cell: reward_score_only
