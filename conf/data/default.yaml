# The embedded default: about a thousand training scenes (250 logs x 4 frames), labeled in a few minutes
# on one machine. Stores live in ${data.root}/dense_<fingerprint> (train, val) and ${data.root}/test_<...>
# (the test split: its size is the evaluation knob evaluation.test_scenes, conf/evaluation/); changing
# anything below but `root` and `verify_checksums` addresses a new store (nothing is mixed or silently
# reused), and the train and val sizes address a new training store only.
root: data
seed: 0
train:
  num_logs: 250
val:
  num_logs: 25
label_ep_normalisation: batch  # GTRS labels: EP normalised over the whole vocabulary (pairwise: per entry)
density:
  metric: pdm_score  # the per-scene KDE runs over this score (any scalar metric of the scorer)
  bandwidth: scott  # scipy.stats.gaussian_kde bw_method: scott | silverman | a positive factor
store_scenes: true  # keep the scenes (stage-2 online labeling, evaluation)
verify_checksums: true  # SHA-256 of every file when a store is opened
