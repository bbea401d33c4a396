# Transfuser-sized features (docs/method.md §2), for the paper-size model (model=paper):
# inputs on the LiDAR grid, 256 x 256 at 0.25 m/px over [-32, 32] m in x and y;
# bev_semantic as Transfuser's semantic map, the front half of that grid: 128 x 256 at 0.25 m/px
# (x in [0, 32] m ahead, y in [-32, 32] m); agents within the LiDAR square, as Transfuser's agent targets.
# Fields not named here keep the defaults of conf/features/default.yaml.
defaults:
  - default
  - _self_

inputs:
  grid:
    x_range: [-32.0, 32.0]
    y_range: [-32.0, 32.0]
    resolution: 0.25

targets:
  grid:
    x_range: [0.0, 32.0]
    y_range: [-32.0, 32.0]
    resolution: 0.25
  agent_x_range: [-32.0, 32.0]
  agent_y_range: [-32.0, 32.0]
