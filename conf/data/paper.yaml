# Paper-size data for a cluster (navtrain has ~100k scenes, navtest ~12k): 50k training scenes.
# Use with vocab=paper; label with a job array, e.g.
#   python label.py data=paper vocab=paper split=none          (the vocabulary, once)
#   python label.py -m data=paper vocab=paper split=train shard='range(0,200)' num_shards=200 ...  (README)
defaults:
  - default
  - _self_
train:
  num_logs: 12500
val:
  num_logs: 500
test:
  num_logs: 3000
