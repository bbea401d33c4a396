"""FlowR2A Lab: reward-conditioned flow-matching planners on a procedural, NAVSIM-compatible world."""

__version__ = "0.1.0"
