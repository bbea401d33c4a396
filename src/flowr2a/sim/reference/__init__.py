"""Reference (slow, per-trajectory) NAVSIM simulator and PDM scorer: the test oracle for flowr2a.sim."""

from flowr2a.sim.reference.score import score_reference
from flowr2a.sim.reference.simulate import simulate_reference

__all__ = ["score_reference", "simulate_reference"]
