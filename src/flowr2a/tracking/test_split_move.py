"""The test split's size in the fingerprints, after it moved from the data config to the evaluation's.

Until then the test split was `data.test.num_logs` (50 logs by default) inside `data`, a training knob:
every run stored then carries it in both its fingerprints (all 268 committed evidence records, 50 logs
each), and a larger test split meant a new training fingerprint, so retraining. Now its size is
`evaluation.test_scenes`, an inference knob. To keep every stored run findable, the fingerprints take a
config written now in the form the stored runs were hashed in:

- the training knobs hold `data.test.num_logs` = LEGACY_TEST_LOGS whatever the test size: the model never
  depended on the test split, so it is a constant here, and every training fingerprint stays;
- `evaluation.test_scenes` enters the inference knobs only when it is not the scenes of those legacy
  logs (LEGACY_TEST_LOGS x world.log.frames_per_log: 200 at the default), so a default run keeps its run
  fingerprint, and a larger test split changes the run fingerprint alone (the trained model is reused).

A record written before the move (its `data` has `test`) is hashed as it was, so it re-fingerprints to the
values it stored whatever its test size. Its test size is then in its training fingerprint: such a run
with another test size than the default is a model of its own to a run made now (none is committed).
`config_of_now` reads such a record's config in today's form, to build its run again (its BEV pictures).
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from flowr2a.world.config import LogConfig

LEGACY_TEST_LOGS = 50  # data.test.num_logs of every run before the move (conf/data/default.yaml's)


def fingerprint_form(training: dict, inference: dict) -> tuple[dict, dict]:
    """(training knobs, inference knobs) as the fingerprints take them (module docstring)."""
    data, evaluation = training.get("data"), inference.get("evaluation")
    if not isinstance(data, dict) or not isinstance(evaluation, dict) or "test" in data:
        return training, inference  # written before the move (or no run config): hashed as it stands
    training = {**training, "data": {**data, "test": {"num_logs": LEGACY_TEST_LOGS}}}
    frames = training.get("world", {}).get("log", {}).get("frames_per_log", LogConfig.frames_per_log)
    if evaluation.get("test_scenes") == LEGACY_TEST_LOGS * frames:
        evaluation = {k: v for k, v in evaluation.items() if k != "test_scenes"}
        inference = {**inference, "evaluation": evaluation}
    return training, inference


def config_of_now(cfg: DictConfig) -> DictConfig:
    """A run config as it is written now: one written before the move (a stored record's, to open its test
    split again) with its `data.test` logs as `evaluation.test_scenes`; any other config as it is."""
    if "test" not in cfg.get("data", {}):
        return cfg
    plain = OmegaConf.to_container(cfg, resolve=True)
    logs = plain["data"].pop("test")["num_logs"]
    frames = plain.get("world", {}).get("log", {}).get("frames_per_log", LogConfig.frames_per_log)
    plain.setdefault("evaluation", {})["test_scenes"] = logs * frames
    return OmegaConf.create(plain)
