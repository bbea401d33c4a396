# iPad (docs/method.md §6.4): K learned proposals of P pose tokens, refined `iterations` times by one shared
# layer anchored on the current poses, and a scorer trained on online simulation of its own proposals
# (BCE on PDMS, ego-area BCE x 2). Reference: 64 proposals, 4 iterations, d = 256; scaled here to the
# embedded default. python train.py model=ipad
kind: ipad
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
num_proposals: 64  # K (reference: 64)
d_model: 64
num_heads: 4
ffn_dim: 256
dropout: 0.0
iterations: 4  # refinement passes of the shared layer (reference: ref_num = 4)
pose_frequencies: 8  # sine frequencies per coordinate of the pose embedding
coord_scale: 32.0  # m, xy / coord_scale before the sine embedding
score_target: pdms  # the scorer's final score (the output maximises it); any scorer metric
sub_scores: [nc_v1, dac, ep_v1, ttc_v1, c]  # extra scorer logits (trained at sub_score_weight)
# losses
trajectory_weight: 1.0  # winner-takes-all L1 over the iterations
trajectory_decay: 0.1  # L <- decay * L_prev + L_i
score_weight: 1.0  # BCE of the target logit against the simulated score (reference final_score_weight 1)
sub_score_weight: 0.0  # reference: 0
ego_area_weight: 2.0  # BCE of [non-drivable, off-route] per pose (reference: 2)
# share of each batch's scenes whose proposals are simulated online for the scorer (reference: 1, on a GPU
# cluster with Ray workers; here a scene's simulation costs ~0.5-1 s of one core, most of a training step)
online_label_fraction: 0.25
