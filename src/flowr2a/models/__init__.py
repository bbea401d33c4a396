"""Planner networks: reward encoder, perception, flow decoder, mode selector."""
