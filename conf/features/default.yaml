# Every field of flowr2a.data.features.FeatureConfig, at the dataclass defaults (tuples as lists): the model
# inputs (a simulated perception BEV + ego status) and the perception / imitation targets of each scene.
# Built with FeatureConfig.from_dict(OmegaConf.to_container(cfg.features)); unknown keys are an error.
# Grids: x forward / y left of the ego rear axle at t0; image row 0 = front, column 0 = left
# (flowr2a.data.raster). The default is small enough for a CPU-trained model; see paper.yaml.

inputs:
  grid:
    x_range: [-16.0, 48.0]  # m behind (-) / ahead (+) of the rear axle
    y_range: [-32.0, 32.0]  # m right (-) / left (+)
    resolution: 1.0  # m per pixel -> 64 x 64
  history_frames: [0, 5, 10, 15]  # 10 Hz history indices: t0-1.5, -1.0, -0.5 s, t0 (one occupancy channel each)
  sensor_range: 50.0  # m from the ego at that frame; objects farther away are not seen
  detection_dropout: 0.05  # probability that an object is missed in one frame
  position_noise_std: 0.2  # m, per axis, box centre
  heading_noise_std: 0.05  # rad
  road_dropout_patches: 2  # candidate patches cut from the drivable-area and centerline channels
  road_dropout_probability: 0.5  # that a candidate patch is cut
  road_dropout_size: [4.0, 12.0]  # m, each side uniform in this range
  seed: 0  # with the scene token, seeds all input noise

targets:
  grid:  # of bev_semantic (NAVSIM Transfuser classes 0..6)
    x_range: [-16.0, 48.0]
    y_range: [-32.0, 32.0]
    resolution: 1.0
  max_agents: 30  # A nearest vehicles in agent_boxes
  agent_x_range: [-16.0, 48.0]  # m, box centres outside are not agent targets
  agent_y_range: [-32.0, 32.0]
  bicycles_as_vehicles: true  # bicycles in bev_semantic class 5 and in agent_boxes
