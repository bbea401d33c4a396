# Every field of flowr2a.data.vocabulary.VocabConfig, at the dataclass defaults (tuples as lists).
# Built with VocabConfig.from_dict(OmegaConf.to_container(cfg.vocab)); unknown keys are an error.
# The embedded default: V = 1024, built in about 20 s on one core.

size: 1024  # V, 256 .. 8192
seed: 0  # source logs, perturbations and k-means initialisation

# source: logged human futures of a split of the vocabulary's own (never train / val / test)
source_split: vocab
source_logs: 16
frames_per_log: 16  # frames cut from each source log, 0.5 s apart (simulating a log is the cost, not a frame)

# perturbed copies of each human trajectory (forward only, headings tangent to the path)
perturbations_per_trajectory: 64
accel_probability: 0.4  # share of copies with a constant-acceleration profile from the logged speed
speed_scale: [0.3, 1.6]  # else: factor on the logged progress along the path
accel: [-6.0, 3.0]  # m/s^2; braking ends in a stop
max_speed: 20.0  # m/s no scaled-up or accelerating copy exceeds (unless the log already does)
yaw_rate_probability: 0.4  # share of copies whose path is bent
yaw_rate: [-0.1, 0.1]  # rad/s at the copy's mean speed
max_curvature_change: 0.2  # 1/m
lateral_probability: 0.3  # share of copies with a lateral ramp (lane change, nudge)
lateral_offset: [0.5, 3.5]  # m, either side
lateral_duration: [2.5, 5.0]  # s of travel at the copy's mean speed
lateral_min_length: 12.0  # m
lateral_start: [0.0, 0.5]  # share of the path before the ramp starts

# generic motion primitives (flowr2a.sim.motion_primitives) at logged speeds
primitive_speeds: 16
primitives_per_speed: 48
primitive_max_heading: 1.8  # rad

# clustering: k-means on the (8, 3) view at 0.5 s
kmeans_iterations: 30
heading_weight: 1.0  # m per rad

# coverage report (build_vocab.py): human futures of held-out logs of the user's world
holdout_split: vocab_holdout
holdout_logs: 50
