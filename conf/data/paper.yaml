# Paper-size data for a cluster (navtrain has ~100k scenes, navtest ~12k): 50k training scenes. The test
# split is an evaluation knob: its paper size, 12,000 scenes (3,000 logs), is evaluation=paper
# (conf/evaluation/paper.yaml) on the same command line. Use with vocab=paper; label with a job array, e.g.
#   python label.py data=paper vocab=paper split=none          (the vocabulary, once)
#   python label.py -m data=paper vocab=paper split=train shard='range(0,200)' num_shards=200 ...  (README)
#   python label.py -m data=paper vocab=paper evaluation=paper split=test shard='range(0,50)' ...
defaults:
  - default
  - _self_
train:
  num_logs: 12500
val:
  num_logs: 500
