# @package _global_
# Table 8: PDMS (and latency) versus the Euler steps K over [0, 1], N = 60, on the full default model.
# python train.py -m grid=denoising_steps
tracking:
  grid: denoising_steps
hydra:
  sweeper:
    params:
      sampling.num_steps: 2,5,10,20,40
      seed: 0,1,2
