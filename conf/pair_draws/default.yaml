# Inverse-density draws of (a, r) pairs: w ~ 1 / (p(s) + eps)^alpha, applied when pairs are drawn.
alpha: 0.6  # 0: uniform over trajectories, 1: uniform over score bins (paper: 0.6)
eps: 0.001  # added to the KDE density before inverting
decoder_draws: 20  # pairs per scene for the flow decoder
selector_draws: 20  # a separate draw for the mode selector
replacement: false
