"""What the entry points run, as library code: building a job from a composed config, a tracked run (train or
reuse, then evaluate) and the tracked evaluation of many inference-only points of one trained model (the
whole study, built on these, is `flowr2a.study`). The scripts at the repository root are thin Hydra / argparse shims over these."""
