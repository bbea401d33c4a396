# Multi-objective: PDMS against the cost of denoising (the Euler steps of the earliest-starting proposal,
# ceil(K (1 - t_min)): the batched decoder calls per scene). Inference
# only: one training. The Pareto front is exported with the trials.
description: PDMS versus denoising cost (Pareto front; inference only)
n_trials: 30
objectives:
  - {metric: selected@all/pdms, direction: maximize}
  - {metric: cost/denoising_steps, direction: minimize}
sampler: nsga2
seed: 0
overrides: [evaluation.split=val, evaluation.latency_scenes=0]
space:
  sampling.num_steps: {type: int, low: 2, high: 40, log: true}
  sampling.t_min: {type: float, low: 0.3, high: 0.9}
