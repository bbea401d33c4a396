# @package _global_
# Figure "mode selector effect": PDMS, EP and TTC of the selector's pick among the first k of the N = 60
# proposals, k = 1 ... 60, one evaluation per seed (selected@k/... in the record). The full default model.
# python train.py -m grid=selector
tracking:
  grid: selector
evaluation:
  proposal_counts: [1, 2, 4, 8, 16, 32]
hydra:
  sweeper:
    params:
      seed: 0,1,2
