"""Flow matching for trajectories: the normalised codec, the probability path and loss, the Euler solver."""
