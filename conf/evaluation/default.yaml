# Inference: how a trained model is evaluated (flowr2a.evaluation.proposal_metrics.EvaluationConfig). Not
# part of the trained model: changing any of it re-evaluates the checkpoint (tracking.reuse_training).
split: test
test_scenes: 200  # the test split's first scenes (whole logs of world.log.frames_per_log); a store of its own
batch_size: 16
proposal_counts: [1, 4]
latency_scenes: 8  # one-scene plans timed per component (Table 7) into the record; 0: none
