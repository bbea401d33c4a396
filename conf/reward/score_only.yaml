# Condition on the overall PDM score alone (paper's coarsest granularity); r_high is the target score.
name: score_only
specs:
  - {name: pdm_score, kind: continuous, noise: true, scale: 1000.0, target: sampled}
guided: [pdm_score]
