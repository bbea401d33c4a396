"""NAVSIM-style evaluation of a planner's proposals and selection with our simulator."""
