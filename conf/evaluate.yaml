# python evaluate.py checkpoint=<run>/checkpoints/last.ckpt [sampling.cfg_scale=3 sampling.num_proposals=16 ...]
# Re-evaluates a trained model with other inference knobs, without training. The reward variant and the
# features and the vocabulary must be the checkpoint's (given as for train.py); a mismatch is an error.
defaults:
  - config
  - _self_
checkpoint: null
hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S_%f}
