"""Which config keys change the trained model and which only change how it is evaluated.

Training knobs (the data, the model, the reward variant, sigma, KDE alpha, the dropout schedule in
`model.reward_encoder`, the loss weights, the stages, the seed...) define the *training fingerprint*: two
runs with the same one train the same model, so the second may reuse the first's checkpoint. Inference
knobs (CFG scale, N, K, t_init and r_high ranges, the selector's weights: `sampling`; the evaluation
settings; a baseline's `model.inference_weights`) are re-evaluated on that checkpoint. Bookkeeping keys
(workers, logger, where runs go) change neither. Every top-level key must be classified: a new config key
that is not is an error, not a silent miss in the fingerprint.
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from flowr2a.config_renames import RENAMED
from flowr2a.fingerprint import fingerprint
from flowr2a.planners import inference_model_keys
from flowr2a.tracking.test_split_move import fingerprint_form
from flowr2a.world.config import legacy_fingerprint_form

TRAINING = (
    "world", "sim", "features", "vocab", "data", "pair_draws", "reward", "model", "stage2_sampling",
    "trainer", "seed", "sigma", "batch_size", "stages", "losses", "optim",
)  # fmt: skip
INFERENCE = ("sampling", "evaluation")
BOOKKEEPING = ("num_workers", "threads", "label_workers", "resume", "logger", "tracking", "checkpoint")
# A renamed key enters the knobs (so the fingerprints, and the MLflow params) under its old name: the runs
# stored before the rename keep their fingerprints, and a record written then (its config spells the old
# name) reads as one written now. new name -> old name.
FINGERPRINT_NAMES = {new: old for old, new in RENAMED.items()}
# Nested keys moved out of a training node: (node, key, "inference" | "bookkeeping"); a planner's
# inference-only `model.*` keys are its registry entry's (`flowr2a.planners`).
MOVED = (("data", "root", "bookkeeping"), *(("model", key, "inference") for key in inference_model_keys()))


def split_knobs(cfg: DictConfig) -> tuple[dict, dict]:
    """(training knobs, inference knobs) of a resolved config, as plain dicts."""
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain = {RENAMED.get(k, k): v for k, v in plain.items()}  # an old record's config: its keys spelled anew
    unknown = sorted(set(plain) - set(TRAINING) - set(INFERENCE) - set(BOOKKEEPING))
    if unknown:
        raise ValueError(
            f"config keys {unknown} are not classified as training, inference or bookkeeping knobs; add them "
            "to flowr2a.tracking.knobs"
        )
    training = {FINGERPRINT_NAMES.get(k, k): plain[k] for k in TRAINING if k in plain}
    if "world" in training:  # world nodes newer than the stored runs enter only when off their default
        training["world"] = legacy_fingerprint_form(training["world"])
    inference = {k: plain[k] for k in INFERENCE if k in plain}
    for node, key, kind in MOVED:
        value = training.get(node, {}).pop(key, None) if isinstance(training.get(node), dict) else None
        if kind == "inference" and value is not None:
            inference[f"{node}.{key}"] = value
    return training, inference


def training_fingerprint(cfg: DictConfig) -> str:
    """The trained model: equal for two runs that would train identically (whatever their inference)."""
    return fingerprints_of(cfg)["training_fingerprint"]


def run_fingerprint(cfg: DictConfig) -> str:
    """The whole experiment: equal for two runs that would train and evaluate identically."""
    return fingerprints_of(cfg)["run_fingerprint"]


def fingerprints_of(cfg: DictConfig) -> dict[str, str]:
    """Both fingerprints of a run, as its record names them, from one split of its knobs. The test split's
    size is hashed in the form the runs stored before it left `data` were (`test_split_move`); the knobs
    themselves (`split_knobs`: the MLflow params) keep the size the run evaluated on."""
    training, inference = fingerprint_form(*split_knobs(cfg))
    return {
        "training_fingerprint": fingerprint(training=training),
        "run_fingerprint": fingerprint(training=training, inference=inference),
    }
