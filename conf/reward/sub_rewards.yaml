# Scalar subscores plus the PDM score. Discrete values v in [0, 1] are class round(v * (num_classes - 1)).
# EP is the safety-masked, scene-normalised progress (`ep_safe`). `scale` multiplies a continuous value
# before its sinusoidal embedding: the reference feeds [0, 1] unscaled (only low frequencies respond);
# x1000, as for diffusion time, lets nearby scores get distinguishable embeddings.
name: sub_rewards
specs:
  - {name: nc, kind: discrete, num_classes: 3}
  - {name: dac, kind: discrete, num_classes: 2}
  - {name: ddc, kind: discrete, num_classes: 3}
  - {name: tlc, kind: discrete, num_classes: 2}
  - {name: ep_safe, kind: continuous, noise: true, scale: 1000.0}
  - {name: ttc, kind: discrete, num_classes: 2}
  - {name: lk, kind: discrete, num_classes: 2}
  - {name: hc, kind: discrete, num_classes: 2}
  - {name: pdm_score, kind: continuous, noise: true, scale: 1000.0}
