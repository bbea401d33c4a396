"""What the entry points run, as library code: building a job from a composed config, a tracked run (train or
reuse, then evaluate), the tracked evaluation of many inference-only points of one trained model, and the
whole study. The scripts at the repository root are thin Hydra / argparse shims over these."""
