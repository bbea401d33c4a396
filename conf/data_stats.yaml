# python data_stats.py [split=train] [out_dir=reports/dataset] [overwrite=true]
# Statistics of a labeled split (label it first with label.py, same world/sim/features/vocab/data).
defaults:
  - world: default
  - sim: navsim
  - features: default
  - vocab: default
  - data: default
  - evaluation: default  # evaluation.test_scenes: the size of the test split (its own store)
  - pair_draws: default
  - _self_
split: train
alphas: [0.0, 0.6, 1.0]  # drawn-score histograms for these pair_draws alphas
draws_per_scene: 20
max_scenes: 2000  # statistics over at most this many scenes, evenly spread (null: all; the default has 1000)
good_score: 0.8  # "good" vocabulary entries: PDM score above this
example_scenes: 2  # BEV pictures of the vocabulary coloured by each reward, for this many scenes
seed: 0
out_dir: reports/dataset  # tables (Markdown + JSON) and figures; an existing folder is refused
overwrite: false
