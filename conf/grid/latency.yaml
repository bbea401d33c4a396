# @package _global_
# Table 7: per-component latency of one-scene plans (perception, reward encoder, denoising, selector) and
# PDMS for N x K x t_min, on the full default model (reused). Latency is a median over
# evaluation.latency_scenes one-scene plans of the test split, on this machine's device.
# python train.py -m grid=latency
tracking:
  grid: latency
evaluation:
  latency_scenes: 16
hydra:
  sweeper:
    params:
      sampling.num_proposals: 4,60
      sampling.num_steps: 10,20
      sampling.t_min: 0.5,0.75
      seed: 0,1,2
