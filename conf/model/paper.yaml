# The paper-size model (d = 256, 4 decoder blocks, 8 heads; reference reward encoder and selector).
# Use with features=paper vocab=paper data=paper on GPUs.
# Sizes that must agree between parts (decoder d_cond / d_context / num_waypoints, selector d_context / d_bev /
# num_waypoints / BEV extent, perception input shapes and poses) are derived from the reward encoder, the
# perception and conf/features.
kind: flowr2a  # the planner (its entry in flowr2a.planners): flowr2a | transfuser | hydra_mdp | diffusiondrive | ipad
perception:
  bev_classes: 7
  stage_channels:
  - 64
  - 128
  - 256
  - 512
  stage_strides:
  - 1
  - 2
  - 2
  - 2
  norm_groups: 8
  bev_channels: 64
  token_grid:
  - 8
  - 8
  d_model: 256
  num_layers: 3
  num_heads: 8
  ffn_dim: 1024
  dropout: 0.0
  command_embedding: false
reward_encoder:
  embed_dim: 256
  cond_dim: 256
  continuous_hidden: 1024
  array_hidden: 512
  fusion_hidden: null
  null_init_std: 0.02
  keep_all: 0.5
  drop_all: 0.1
  drop_each: 0.4
  drop_each_p: 0.5
decoder:
  d_model: 256
  num_blocks: 4
  num_heads: 8
  ffn_mult: 4
  agent_dropout: 0.1
  d_time: 256
  pose_dim: 4
  pose_frequencies: 16
  pose_scale: 6.283185307179586
  time_scale: 1000.0
selector:
  d_model: 512
  layers: 2
  heads: 16
  ffn_mult: 4
  dropout: 0.2
  coord_clamp: 32.0
  num_frequencies: 8
  head_hidden_blocks: 2
  stage2_heads: true
  ttc_time_steps: 40
codec:
  x_offset: 1.2
  x_span: 56.9
  y_offset: 20.0
  y_span: 46.0
  range: 2.0
flow_min_denominator: 0.05
ttc_time_cap: ${sim.ttc_time_horizon}  # s: the selector's ttc_time scale: the simulator's cap
