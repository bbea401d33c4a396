# @package _global_
# Table 4a: reward condition granularity, the sub_rewards variant (sigma 0.05).
defaults:
  - override /reward: sub_rewards
sigma: 0.05
tracking:
  cell: reward_sub_rewards
