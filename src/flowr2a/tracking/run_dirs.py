"""Run identifiers that stay distinct for runs started together, on one machine or many.

An id is the UTC start time to the microsecond (so folders sort by start) and 8 random hex digits
(so two processes that start in the same microsecond, or on two machines, still differ). `${run_id:}` is
the OmegaConf resolver the configs use for Hydra's run folders; the run record is then created with an
exclusive open, so even an id collision could never make two runs share a record.
"""

from __future__ import annotations

import datetime as dt
import secrets

from omegaconf import OmegaConf


def new_run_id() -> str:
    now = dt.datetime.now(dt.timezone.utc)
    return f"{now:%Y-%m-%d_%H-%M-%S_%f}-{secrets.token_hex(4)}"


def register_resolvers() -> None:
    """Make `${run_id:}` and `${add:a,b}` (a grid's paired ranges, e.g. s_max = s_min + 0.05) available to
    Hydra configs. Idempotent; done when this module is imported, so a launcher's worker process that
    unpickles a task function referring to it has them too."""
    if not OmegaConf.has_resolver("run_id"):
        OmegaConf.register_new_resolver("run_id", new_run_id, use_cache=False)
    if not OmegaConf.has_resolver("add"):
        OmegaConf.register_new_resolver("add", lambda a, b: round(float(a) + float(b), 10))


register_resolvers()
