# @package _global_
# FlowR2A versus Hydra-MDP, diagnosed (reports/paper/table_data_scale.md): 250 training logs (the default,
# 1,000 scenes: Table 1's runs) against 500 (2,000 scenes, a store of its own, labeled once). Seed 0.
# python train.py -m grid=data_scale
tracking:
  grid: data_scale
hydra:
  sweeper:
    params:
      model: default,hydra_mdp
      data.train.num_logs: 250,500
      seed: 0
