# python world_stats.py [num_logs=..] [frames=[0,2]] [num_trajectories=..] [out_dir=..]
defaults:
  - world: default
  - sim: navsim
  - _self_

seed: 0
split: stats
num_logs: 100
frames: [0, 2]  # which frames of each log (0 .. world.log.frames_per_log - 1)
num_trajectories: 512  # generic motion primitives scored per scene
stats:
  good_threshold: 0.8
  mode_distance: 4.0
  progress_bins: 5
  lane_width: 3.5
  stopped_speed: 1.0
out_dir: reports/world_stats  # tables (Markdown + JSON) and figures; an existing folder is refused
overwrite: false
