# python draw_features.py [seed=..] [split=..] [log_index=..] [frame=..] [features=paper] [out=..]
defaults:
  - world: default
  - features: default
  - _self_

seed: 0
split: train
log_index: 0
frame: 0  # frame of the log, 0 .. world.log.frames_per_log - 1 (0.5 s apart)
out: outputs/features.png  # overwritten if it exists; relative to the directory the script is run from
