# Scalar subscores plus the PDM score. Discrete values v in [0, 1] are class round(v * (num_classes - 1)).
# EP is the safety-masked, scene-normalised progress (`ep_safe`). `scale` multiplies a continuous value
# before its sinusoidal embedding: the reference feeds [0, 1] unscaled (only low frequencies respond);
# x1000, as for diffusion time, lets nearby scores get distinguishable embeddings.
# `target`: what r_high asks of a guided reward, its best value; "sampled": the target score drawn per
# proposal from U[sampling.s_min, s_max].
# `guided`: the paper's r_high subset (NC, HC, target score, ttc_time, ego_area) mapped onto scalars: TTC is
# ttc_time's scalar counterpart (no TTC event over the horizon), and ego_area's two per-step flags
# [non-drivable, oncoming] are DAC and DDC (every step drivable, none against traffic); TLC, EP and LK are
# nulled as in the paper.
name: sub_rewards
specs:
  - {name: nc, kind: discrete, num_classes: 3, target: 1.0}
  - {name: dac, kind: discrete, num_classes: 2, target: 1.0}
  - {name: ddc, kind: discrete, num_classes: 3, target: 1.0}
  - {name: tlc, kind: discrete, num_classes: 2, target: 1.0}
  - {name: ep_safe, kind: continuous, noise: true, scale: 1000.0, target: 1.0}
  - {name: ttc, kind: discrete, num_classes: 2, target: 1.0}
  - {name: lk, kind: discrete, num_classes: 2, target: 1.0}
  - {name: hc, kind: discrete, num_classes: 2, target: 1.0}
  - {name: pdm_score, kind: continuous, noise: true, scale: 1000.0, target: sampled}
guided: [nc, dac, ddc, ttc, hc, pdm_score]
