"""What scoring a set of P trajectories in one scene returns: one (P,) array per metric, plus arrays."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

# The hard constraints: the safety and rule checks a good plan must pass (score 1), which every statistics
# of the world and the data counts violations of (EPDMS multiplies by the first four and weights TTC).
HARD_CONSTRAINTS = ("nc", "dac", "ddc", "tlc", "ttc")
# Scalar metrics, each (P,). Names follow NAVSIM's sub-scores.
SCALAR_METRICS = (
    "nc",  # no at-fault collision {0, 0.5, 1}
    "nc_v1",  # v1: the same without dropping tracks that touch the ego at t0
    "dac",  # drivable area compliance {0, 1}
    "ddc",  # driving direction compliance, v2 (intersections excluded) {0, 0.5, 1}
    "ddc_v1",  # v1 form (no intersection exclusion; weight 0 in PDMS)
    "tlc",  # traffic light compliance {0, 1}
    "ttc",  # time to collision within bound, v2 (t <= 31) {0, 1}
    "ttc_v1",  # v1 (t <= 40, 5 s observation) {0, 1}
    "progress",  # raw centerline progress [m], >= 0
    "ep",  # ego progress, v2 form [0, 1]
    "ep_v1",  # ego progress, v1 form (masked numerator) [0, 1]
    "ep_safe",  # FlowR2A's safety-masked EP: EP * [NC = 1 and TTC = 1] / max over the scored set
    "lk",  # lane keeping {0, 1}
    "c",  # v1 comfort {0, 1}
    "hc",  # history comfort {0, 1}
    "ec",  # two-frame extended comfort {0, 1}, NaN where undefined
    "pdms",  # PDMS v1
    "pdm_score",  # v2 score without EC (what the scorer writes, denominator 14)
    "epdms",  # EPDMS v2 after the human filter; EC term dropped where EC is NaN
    "collision_step",  # first at-fault collision step, -1 if none
    "ttc_step",  # first v2 TTC violation step, -1 if none
)


@dataclass
class ScoreResult:
    nc: np.ndarray
    nc_v1: np.ndarray
    dac: np.ndarray
    ddc: np.ndarray
    ddc_v1: np.ndarray
    tlc: np.ndarray
    ttc: np.ndarray
    ttc_v1: np.ndarray
    progress: np.ndarray
    ep: np.ndarray
    ep_v1: np.ndarray
    ep_safe: np.ndarray
    lk: np.ndarray
    c: np.ndarray
    hc: np.ndarray
    ec: np.ndarray
    pdms: np.ndarray
    pdm_score: np.ndarray
    epdms: np.ndarray
    collision_step: np.ndarray
    ttc_step: np.ndarray
    # (P, 40) seconds: smallest projection offset of a TTC violation at steps 1..40, else the 1.5 s cap
    ttc_time: np.ndarray
    ego_area: np.ndarray  # (P, 8, 2) bool: [non-drivable, off-route] at steps 5, 10, ..., 40 (0.5 ... 4.0 s)
    states: np.ndarray  # (P, 41, 11) simulated states

    def __len__(self) -> int:
        return len(self.nc)

    def metrics(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in SCALAR_METRICS}

    def select(self, index) -> ScoreResult:
        return ScoreResult(**{f.name: getattr(self, f.name)[index] for f in fields(self)})
