# The paper's final reward set (reference RewardEncoderV7): sub_rewards with the binary DAC and TTC
# replaced by per-timestep arrays, ego_area (8 steps x 2 flags) and ttc_time (40 steps, seconds in [0, 1.5]).
name: per_timestep
specs:
  - {name: nc, kind: discrete, num_classes: 3}
  - {name: ego_area, kind: array, shape: [8, 2]}
  - {name: ddc, kind: discrete, num_classes: 3}
  - {name: tlc, kind: discrete, num_classes: 2}
  - {name: ep_safe, kind: continuous, noise: true, scale: 1000.0}
  - {name: ttc_time, kind: array, shape: [40]}
  - {name: lk, kind: discrete, num_classes: 2}
  - {name: hc, kind: discrete, num_classes: 2}
  - {name: pdm_score, kind: continuous, noise: true, scale: 1000.0}
