# The paper-size evaluation: the test split of data=paper (navtest has ~12k scenes): 12,000 scenes, 3,000
# logs. python train.py data=paper vocab=paper evaluation=paper ...
defaults:
  - default
  - _self_
test_scenes: 12000
