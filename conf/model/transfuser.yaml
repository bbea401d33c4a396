# Transfuser (docs/method.md §6.1): the imitation planner. The perception encoder's trajectory head (an MLP,
# L1 to the human trajectory at losses.perception.imitation) is its one proposal; it trains with the
# perception losses alone, for stages.stage1_epochs (no stage 2). python train.py model=transfuser
kind: transfuser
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
