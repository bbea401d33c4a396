# CFG scale and the sampling ranges of r_high (s_min, s_max) and t_init (t_min, t_max), on one trained
# model: only inference knobs, so the first trial trains the default model (or reuses one from the run
# store) and every other trial re-evaluates its checkpoint. Tuned on the validation split, never on test.
description: CFG scale and sampling ranges (inference only; one training)
n_trials: 30
objectives:
  - {metric: selected@all/pdms, direction: maximize}
sampler: tpe
seed: 0
overrides: [evaluation.split=val, evaluation.latency_scenes=0]
space:
  sampling.cfg_scale: {type: float, low: 1.0, high: 10.0}
  sampling.s_max: {type: float, low: 0.8, high: 1.0}
  sampling.s_min: {type: float, low: 0.5, high: "@sampling.s_max"}
  sampling.t_max: {type: float, low: 0.6, high: 1.0}
  sampling.t_min: {type: float, low: 0.2, high: "@sampling.t_max"}
