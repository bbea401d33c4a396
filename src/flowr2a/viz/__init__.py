"""Pictures of scenes and scored trajectory sets."""

from flowr2a.viz.bev import draw_scene

__all__ = ["draw_scene"]
