# python train.py [reward=score_only|sub_rewards|per_timestep] [sigma=0.05] [model=paper] [trainer=gpu] ...
# The main job on the embedded default: label the data if missing, train (stage 1), evaluate on the test
# split, print the results table and write the run's record into its Hydra output folder.
defaults:
  - world: default
  - sim: navsim
  - features: default
  - vocab: default
  - data: default
  - sampler: default
  - reward: per_timestep
  - model: default
  - sampling: default
  - trainer: cpu
  - logger: csv
  - _self_
seed: 0
sigma: 0.05  # std of the Gaussian noise on the continuous rewards (EP, PDM score), training only
batch_size: 32
num_workers: 0  # DataLoader workers (0: in the training process)
label_workers: null  # processes labeling missing data; null: every core given
resume: null  # a checkpoint path to continue from (e.g. <run>/checkpoints/last.ckpt)
losses:
  decoder: 40.0
  selector: 10.0
  perception:
    agent_class: 10.0
    agent_box: 1.0
    bev: 14.0
    imitation: 10.0
    match_class: 10.0
    match_xy: 1.0
optim:
  lr: 0.0003
  weight_decay: 0.0001
  warmup_fraction: 0.03
  min_lr: 0.000001
evaluation:
  split: test
  batch_size: 16
  proposal_counts: [1, 4]
hydra:
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweep:
    dir: outputs/train_multirun/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
