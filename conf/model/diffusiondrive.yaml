# DiffusionDrive (docs/method.md §6.3): 20 k-means anchors of the training human trajectories, truncated
# diffusion from the noised anchors, a cascade decoder with per-mode regression and classification, the
# winner-takes-all L1 + focal loss. Reference d = 256, 8 heads, FFN 1024, time MLP 1024; scaled here to the
# embedded default. python train.py model=diffusiondrive
kind: diffusiondrive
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
num_anchors: 20
kmeans_iterations: 30
kmeans_seed: 0
d_model: 64
num_layers: 2  # cascade depth
num_heads: 4
ffn_dim: 256
dropout: 0.0  # reference: 0.1 in the attention blocks
pose_frequencies: 8  # sine frequencies per coordinate of the query embedding (reference: 16)
d_time: 64  # sinusoidal width of the diffusion step embedding (reference: 256)
cls_prior: 0.01  # the classification bias starts at logit(cls_prior)
# truncated diffusion: DDPM step indices (larger is noisier), scaled-linear betas
num_train_timesteps: 1000
beta_start: 0.0001
beta_end: 0.02
train_max_timestep: 50  # training noise t ~ U{0 .. 49}
inference_noise_timestep: 8  # the anchors' noise at inference (inference-time knob)
inference_timesteps: [10, 0]  # the decoder passes' step labels, a DDIM step between them (inference-time knob)
codec:  # xy normalisation onto [-range, range] (heading fields unused)
  x_offset: 1.2
  x_span: 56.9
  y_offset: 20.0
  y_span: 46.0
  range: 1.0
# losses (per cascade layer, summed, times trajectory_weight)
classification_weight: 10.0
regression_weight: 8.0
trajectory_weight: 12.0
focal_alpha: 0.25
focal_gamma: 2.0
