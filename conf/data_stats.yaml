# python data_stats.py [split=train] [out_dir=reports/dataset] [overwrite=true]
# Statistics of a labeled split (label it first with label.py, same world/sim/features/vocab/data).
defaults:
  - world: default
  - sim: navsim
  - features: default
  - vocab: default
  - data: default
  - sampler: default
  - _self_
split: train
alphas: [0.0, 0.6, 1.0]  # sampled-score histograms for these sampler alphas
draws_per_scene: 20
example_scenes: 2  # BEV pictures of the vocabulary coloured by each reward, for this many scenes
seed: 0
out_dir: reports/dataset  # tables (Markdown + JSON) and figures; an existing folder is refused
overwrite: false
