"""Optuna searches over the Hydra configs (`sweeps/<name>.yaml`, driven by `search.py`)."""
