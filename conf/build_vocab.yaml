# python build_vocab.py [vocab=paper] [vocab.size=..] [out_dir=..] [overwrite=true]
defaults:
  - world: default
  - vocab: default
  - _self_

out_dir: reports/vocabulary  # vocabulary (.npy + .json), picture, coverage README and JSON; an existing result is refused
overwrite: false
