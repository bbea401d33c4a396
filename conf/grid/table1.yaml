# @package _global_
# Table 1: FlowR2A (N = 60) against the planners of the other paradigms on the same data, perception and
# evaluation: Transfuser (imitation, 1 proposal), Hydra-MDP (scoring the vocabulary), DiffusionDrive (20
# anchors), iPad (64 refined proposals). 5 trainings x 3 seeds (FlowR2A's is the default model, shared with
# the other grids).
# python train.py -m grid=table1
tracking:
  grid: table1
hydra:
  sweeper:
    params:
      model: default,transfuser,hydra_mdp,diffusiondrive,ipad
      seed: 0,1,2
