# KDE alpha of the inverse-density pair draws: a training knob, so every trial trains a model (stage 1 +
# stage 2) and is evaluated on the validation split. Trials whose validation loss lags the median of the
# trials so far at the same epoch are pruned through Lightning (the run is recorded as `pruned`).
description: KDE alpha (retrains every trial, median pruning on the validation loss)
n_trials: 8
objectives:
  - {metric: selected@all/pdms, direction: maximize}
sampler: tpe
seed: 0
pruning: {kind: median, monitor: val_loss, warmup_epochs: 2}
overrides: [evaluation.split=val, evaluation.latency_scenes=0]
space:
  pair_draws.alpha: {type: float, low: 0.0, high: 1.0}
