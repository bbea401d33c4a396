# Condition on the overall PDM score alone (paper's coarsest granularity).
name: score_only
specs:
  - {name: pdm_score, kind: continuous, noise: true, scale: 1000.0}
