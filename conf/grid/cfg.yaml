# @package _global_
# Figure "CFG" (left of the CFG / selector figure): single-proposal PDMS versus the CFG scale w, on the
# per-timestep models of Table 4 (reused). w = 1: conditional branch only; w = 0: the null branch only.
# python train.py -m grid=cfg
defaults:
  - /preset/single_proposal
tracking:
  grid: cfg
hydra:
  sweeper:
    params:
      sampling.cfg_scale: 0.0,1.0,2.0,3.0,5.0,7.0,10.0
      seed: 0,1,2
