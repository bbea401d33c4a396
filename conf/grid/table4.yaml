# @package _global_
# Tables 4a + 4b: reward condition granularity (score only, + sub-rewards, + per-timestep; sigma 0.05) and
# reward noise augmentation (sigma 0, 0.02, 0.05; per-timestep), single proposal, 3 seeds.
# 5 distinct models x 3 seeds = 15 trainings (per_timestep at sigma 0.05 is in both tables).
# python train.py -m grid=table4
defaults:
  - /preset/single_proposal
tracking:
  grid: table4
hydra:
  sweeper:
    params:
      cell: reward_score_only,reward_sub_rewards,reward_per_timestep,sigma_0,sigma_002
      seed: 0,1,2
