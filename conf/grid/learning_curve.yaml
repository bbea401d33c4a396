# @package _global_
# FlowR2A versus Hydra-MDP, diagnosed (reports/paper/table_learning_curve.md): each planner trained for 4, 8
# (the default: Table 1's runs) and 16 stage-1 epochs, each to the end of its own schedule; its pick and the
# best of its proposals (oracle). Seed 0: a trend, at the cost of 4 new trainings.
# python train.py -m grid=learning_curve
tracking:
  grid: learning_curve
hydra:
  sweeper:
    params:
      model: default,hydra_mdp
      stages.stage1_epochs: 4,8,16
      seed: 0
