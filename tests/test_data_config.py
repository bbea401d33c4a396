"""The dataset configs: YAML equals the dataclass defaults, the paper config composes, bad values are named,
and the labeling entry point composes with the launchers it documents."""

from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from flowr2a.data.config import DataConfig, PairDrawsConfig
from flowr2a.fingerprint import fingerprint

CONF = Path(__file__).resolve().parents[1] / "conf"


def test_yaml_defaults_equal_the_dataclasses():
    assert DataConfig.from_dict(yaml.safe_load((CONF / "data" / "default.yaml").read_text())) == DataConfig()
    assert (
        PairDrawsConfig.from_dict(yaml.safe_load((CONF / "pair_draws" / "default.yaml").read_text()))
        == PairDrawsConfig()
    )


@pytest.mark.parametrize("launcher", ["basic", "joblib", "submitit_slurm", "submitit_local"])
def test_label_config_composes_with_paper_data_and_launchers(launcher):
    with initialize_config_dir(str(CONF), version_base=None):
        cfg = compose(
            "label",
            overrides=["data=paper", "vocab=paper", f"hydra/launcher={launcher}"],
            return_hydra_config=True,
        )
    data = DataConfig.from_dict(OmegaConf.to_container(cfg.data, resolve=True))
    assert data.train.num_logs * 4 >= 40_000 and cfg.vocab.size == 8192
    assert data.density == DataConfig().density  # inherited from data/default
    target = cfg.hydra.launcher._target_
    expected = {"basic": "BasicLauncher", "joblib": "JoblibLauncher", "submitit_slurm": "SlurmLauncher"}
    assert target.endswith(expected.get(launcher, "LocalLauncher")), target


@pytest.mark.parametrize(
    "node, message",
    [
        ({"train": {"num_logs": 0}}, "data.train.num_logs=0 must be >= 1"),
        ({"density": {"metric": "pdm"}}, "data.density.metric='pdm'; allowed:"),
        ({"density": {"bandwidth": -1}}, "data.density.bandwidth=-1"),
        ({"label_ep_normalisation": "global"}, "label_ep_normalisation='global'"),
        ({"shards": 4}, r"unknown keys \['shards'\] in data"),
    ],
)
def test_bad_data_config_is_named(node, message):
    with pytest.raises(ValueError, match=message):
        DataConfig.from_dict(node)


def test_fingerprint_is_canonical():
    a = fingerprint(data=DataConfig(), pair_draws=PairDrawsConfig())
    b = fingerprint(pair_draws=PairDrawsConfig.from_dict({"alpha": 0.6}), data=DataConfig.from_dict({}))
    assert a == b
    assert a != fingerprint(data=DataConfig(), pair_draws=PairDrawsConfig(alpha=0.5))
    # An integer given for a float field (`pair_draws.alpha=1` on the command line) is the same config.
    assert PairDrawsConfig.from_dict({"alpha": 1}) == PairDrawsConfig(alpha=1.0)
    assert fingerprint(s=PairDrawsConfig.from_dict({"alpha": 1})) == fingerprint(s=PairDrawsConfig(alpha=1.0))
