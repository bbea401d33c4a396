defaults:
  - gpu
  - _self_
devices: -1
strategy: ddp_find_unused_parameters_true  # stage 1 leaves the stage-2 heads unused, stage 2 freezes all but the selector
