# @package _global_
# Table 9: the selector's aggregation weights (w_EP, w_TTC, w_HC): the default (1, 1, 1), NAVSIM's official
# (5, 5, 2), and (1, 2, 1), (1, 3, 1), on the full default model (reused).
# python train.py -m grid=selector_weights
tracking:
  grid: selector_weights
hydra:
  sweeper:
    params:
      sampling.score_weights: "choice({ep:1.0,ttc:1.0,hc:1.0},{ep:5.0,ttc:5.0,hc:2.0},{ep:1.0,ttc:2.0,hc:1.0},{ep:1.0,ttc:3.0,hc:1.0})"
      seed: 0,1,2
