# python label.py [split=train|val|test|all] [shard=i/n] [num_workers=N]
# Parallel shards on one machine (build the vocabulary first with split=none, so the jobs do not all wait on it):
#   python label.py split=none && python label.py -m shard=0/4,1/4,2/4,3/4 num_workers=1 hydra/launcher=joblib
# On SLURM:  python label.py -m shard='range(0,64)' num_shards=64 hydra/launcher=submitit_slurm ...
defaults:
  - world: default
  - sim: navsim
  - features: default
  - vocab: default
  - data: default
  - evaluation: default  # evaluation.test_scenes: the size of the test split (its own store)
  - _self_
split: all  # train | val | test | all (the same shard of every split) | none (vocabulary + manifest only)
shard: 0/1  # i/n: the i-th of n contiguous ranges of each split's logs (or an index i with num_shards)
num_shards: null  # with an integer shard: shard='range(0,64)' num_shards=64 sweeps 64 shards
num_workers: null  # processes labeling logs side by side; null: every core this process is given
hydra:
  run:
    dir: outputs/label/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweep:
    dir: outputs/label/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
