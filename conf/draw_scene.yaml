# python draw_scene.py [seed=..] [split=..] [log_index=..] [frame=..] [metric=..] [num_trajectories=..] ...
defaults:
  - world: default
  - sim: navsim
  - _self_

seed: 0
split: train
log_index: 0
frame: 0  # frame of the log, 0 .. world.log.frames_per_log - 1 (0.5 s apart)
metric: epdms  # any ScoreResult scalar field (flowr2a.sim.result.SCALAR_METRICS)
num_trajectories: 300  # motion primitives scored (batched scorer) and drawn
extent: 60  # m around the ego
out: outputs/scene.png  # overwritten if it exists; relative to the directory the script is run from
