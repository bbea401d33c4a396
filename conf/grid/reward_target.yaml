# @package _global_
# Figure "reward ablation": single-proposal PDMS versus a fixed target score r_high = s (s_min = s_max = s)
# for the Table 4 models (their trainings are reused: only the inference knobs differ). 5 x 6 x 3 evaluations.
# python train.py -m grid=reward_target
defaults:
  - /preset/single_proposal
tracking:
  grid: reward_target
sampling:
  s_max: ${sampling.s_min}
hydra:
  sweeper:
    params:
      cell: reward_score_only,reward_sub_rewards,reward_per_timestep,sigma_0,sigma_002
      sampling.s_min: 0.5,0.6,0.7,0.8,0.9,1.0
      seed: 0,1,2
