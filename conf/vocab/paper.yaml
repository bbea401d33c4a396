# The paper's vocabulary size (8192, as GTRS / Hydra-MDP), from eight times the source logs, so that each
# entry still averages about twenty trajectories. Use with data=paper.
defaults:
  - default
  - _self_
size: 8192
source_logs: 128
