# @package _global_
# Anchored sampling against sampling from noise (the paper's method section; reports/paper/claims.md):
# the default model's 60 proposals with t_init = 0 for every proposal (pure noise, the anchor unused). Its
# anchored counterpart, t_init ~ U[0.5, 0.9], is Table 1's FlowR2A row: the same models (inference only).
# python train.py -m grid=anchoring
tracking:
  grid: anchoring
sampling:
  t_min: 0.0
  t_max: 0.0
hydra:
  sweeper:
    params:
      seed: 0,1,2
