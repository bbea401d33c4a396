# Hydra-MDP / GTRS-Dense (docs/method.md §6.2): scores every vocabulary entry (vocab.size of them) with one
# head per sub-score (BCE against the entry's simulated labels) and an imitation head (cross-entropy
# against softmax(-d^2 / imitation_temperature)); picks the argmax of the weighted log-score aggregation.
# Reference d = 256, 3 layers, 8 heads, FFN 1024, head MLPs 1024 wide; scaled here to the embedded default.
# python train.py model=hydra_mdp
kind: hydra_mdp
perception:  # the shared perception encoder, at conf/model/default.yaml's size (all planners alike)
  bev_classes: 7
  stage_channels: [16, 32, 64, 64]
  stage_strides: [1, 2, 2, 2]
  norm_groups: 8
  bev_channels: 32
  token_grid: [8, 8]
  d_model: 64
  num_layers: 2
  num_heads: 4
  ffn_dim: 256
  dropout: 0.0
  command_embedding: false
d_model: 64
num_layers: 2  # decoder layers over the scene tokens (reference: 3)
num_heads: 4
ffn_dim: 256
dropout: 0.0
head_hidden: 256  # width of every head's MLP (reference: 1024)
score_heads:  # sub-score heads and their BCE loss weights; names are the dataset's label metrics (v1 here)
  nc_v1: 3.0
  dac: 3.0
  ttc_v1: 4.0
  ep_v1: 2.0
  c: 1.0
imitation_weight: 1.0
imitation_temperature: 0.5  # sigma of the imitation target softmax(-d^2 / sigma)
train_vocab_fraction: 1.0  # share of the vocabulary scored per training step (GTRS-Dense's dropout: 0.5)
# Inference-time knobs (no retraining): score = imi * log softmax(imi) + sum_{gates} w log sigma(s)
#   + average * log(sum_{averaged} w sigma(s)); gates: nc, nc_v1, dac, ddc, ddc_v1, tlc; averaged: ep, ep_v1,
#   ttc, ttc_v1, c, lk, hc. Default: the NAVSIM-v1 form 0.05 imi + 0.5 NC + 0.5 DAC + 8 log(5 TTC + 2 C + 5 EP).
# Tune on the validation split: python evaluate.py checkpoint=<run>/checkpoints/last.ckpt model=hydra_mdp \
#   evaluation.split=val model.inference_weights.ep_v1=3.0
inference_weights:
  imi: 0.05
  nc_v1: 0.5
  dac: 0.5
  average: 8.0
  ttc_v1: 5.0
  c: 2.0
  ep_v1: 5.0
