"""The NAVSIM-compatible simulator and PDM scorer (docs/scoring.md). A bare "§x" in the docstrings and
comments of this package is section x of docs/scoring.md."""
