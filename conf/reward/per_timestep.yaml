# The paper's final reward set (reference RewardEncoderV7): sub_rewards with the binary DAC and TTC
# replaced by per-timestep arrays, ego_area (8 steps x 2 flags) and ttc_time (40 steps, seconds in [0, 1.5]).
# `target`: what r_high asks of a guided reward, its best value (the paper's code: the maximum of each
# entry); "sampled": the target score drawn per proposal from U[sampling.s_min, s_max].
# `guided`: the paper's r_high subset (App. "Reward Subset for Classifier-Free Guidance"): NC, HC and the
# target score, and the two per-timestep arrays (no near collision, on drivable area and on route at every
# step); DDC, TLC, EP and LK are nulled, their best values being scene-dependent. `sampling.guided_rewards`
# defaults to this list.
name: per_timestep
specs:
  - {name: nc, kind: discrete, num_classes: 3, target: 1.0}
  - {name: ego_area, kind: array, shape: [8, 2], target: 0.0}  # [non-drivable, oncoming] flags all clear
  - {name: ddc, kind: discrete, num_classes: 3, target: 1.0}
  - {name: tlc, kind: discrete, num_classes: 2, target: 1.0}
  - {name: ep_safe, kind: continuous, noise: true, scale: 1000.0, target: 1.0}
  - {name: ttc_time, kind: array, shape: [40], target: "${sim.ttc_time_horizon}"}  # s: no TTC event
  - {name: lk, kind: discrete, num_classes: 2, target: 1.0}
  - {name: hc, kind: discrete, num_classes: 2, target: 1.0}
  - {name: pdm_score, kind: continuous, noise: true, scale: 1000.0, target: sampled}
guided: [nc, hc, pdm_score, ttc_time, ego_area]
