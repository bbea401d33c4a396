# Inference: Euler steps K, CFG scale w, N proposals, r_high PDM target ~ U[s_min, s_max], t_init ~ U[t_min, t_max].
num_steps: 20
cfg_scale: 5.0
num_proposals: 60
s_min: 0.9
s_max: 1.0
t_min: 0.5
t_max: 0.9
guided_rewards: ${reward.guided}  # r_high's rewards (default: the variant's paper subset); the others are null
score_weights: {ep: 1.0, ttc: 1.0, hc: 1.0}  # the selector's w_k of EP, TTC, HC (Table 9); inference only
