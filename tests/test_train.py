"""The training entry point: bad input fails before any work, and a tiny end-to-end train + evaluate run
writes finite metrics into its record."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import train  # noqa: E402  (the entry point lives at the repository root)

TINY = [
    "data.train.num_logs=3",
    "data.val.num_logs=1",
    "data.test.num_logs=1",
    "vocab.size=256",
    "vocab.source_logs=2",
    "vocab.holdout_logs=1",
    "trainer.max_epochs=1",
    "batch_size=4",
    "sampling.num_proposals=4",
    "sampling.num_steps=4",
    "evaluation.batch_size=4",
]


def composed(*overrides: str):
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize(
    "override, message",
    [
        ("sigma=-0.1", "sigma=-0.1 must be >= 0"),
        ("sampling.s_min=0.95", "s_min"),
        ("sampling.t_max=1.5", "t_max"),
        ("sampling.num_proposals=0", "num_proposals"),
        ("sampling.num_steps=0", "num_steps"),
    ],
)
def test_bad_input_fails_before_any_work(override, message, tmp_path):
    overrides = [f"data.root={tmp_path}", override]
    if override.startswith("sampling.s_min"):
        overrides.append("sampling.s_max=0.9")
    with pytest.raises(ValueError, match=message):
        train.build(composed(*overrides))
    assert not any(tmp_path.iterdir())  # nothing was labeled or written


def test_unknown_reward_variant_names_the_choices():
    with pytest.raises(Exception, match="per_timestep"):
        composed("reward=per_step")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny train + evaluate run (3 training logs, 1 epoch, 4 proposals)."""
    root = tmp_path_factory.mktemp("train")
    run_dir = root / "run"
    command = [
        sys.executable,
        str(ROOT / "train.py"),
        f"data.root={root / 'data'}",
        f"hydra.run.dir={run_dir}",
        *TINY,
    ]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return root, run_dir


def test_tiny_end_to_end_run_writes_finite_metrics(trained):
    _, run_dir = trained
    record = json.loads((run_dir / "metrics.json").read_text())
    metrics = record["metrics"]
    assert metrics["scenes"] == 4
    for key in ("selected@all/pdms", "selected@1/epdms", "anchor/pdms", "proposals/pdms_std", "oracle/pdms"):
        assert math.isfinite(metrics[key]) and 0 <= metrics[key] <= 1, key
    assert metrics["oracle/pdms"] >= metrics["selected@all/pdms"] >= 0
    assert record["config"]["sigma"] == 0.05


def test_resume_continues_from_the_checkpoint(trained):
    import torch

    root, run_dir = trained
    checkpoint = run_dir / "checkpoints" / "last.ckpt"
    steps = torch.load(checkpoint, weights_only=False)["global_step"]
    second = root / "second"
    command = [sys.executable, str(ROOT / "train.py"), f"data.root={root / 'data'}", *TINY, f"hydra.run.dir={second}",
               f"resume={checkpoint}", "trainer.max_epochs=2", "sampling.num_proposals=1"]  # fmt: skip
    subprocess.run(command, cwd=ROOT, check=True, capture_output=True, timeout=600)
    state = torch.load(second / "checkpoints" / "last.ckpt", weights_only=False)
    assert state["epoch"] == 1 and state["global_step"] == 2 * steps  # one more epoch, not two from scratch
    assert state["hyper_parameters"]["sigma"] == 0.05  # the config travels inside the checkpoint


def test_evaluate_reuses_the_checkpoint_with_other_inference_knobs(trained):
    root, run_dir = trained
    checkpoint = run_dir / "checkpoints" / "last.ckpt"
    base = [
        sys.executable,
        str(ROOT / "evaluate.py"),
        f"data.root={root / 'data'}",
        *TINY,
        f"checkpoint={checkpoint}",
    ]
    out = root / "eval"
    subprocess.run([*base, "sampling.num_proposals=2", "sampling.cfg_scale=1", f"hydra.run.dir={out}"],
                   cwd=ROOT, check=True, capture_output=True, timeout=600)  # fmt: skip
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert math.isfinite(metrics["selected@all/pdms"])
    wrong = subprocess.run([*base, "reward=score_only", f"hydra.run.dir={root / 'wrong'}"],
                           cwd=ROOT, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert wrong.returncode != 0 and "was trained with reward=" in wrong.stderr


def test_reward_noise_only_in_training(trained, monkeypatch):
    from flowr2a.data.pipeline import open_store_split

    root, _ = trained
    cfg = composed(f"data.root={root / 'data'}", *TINY)
    job, module, data, _, _ = train.build(cfg)
    split, vocab = open_store_split(job, data.vocab_cfg, "train")
    from flowr2a.data.dataset import DenseRewardDataset

    batch = next(iter(DenseRewardDataset(split, vocab, data.sampler).loader(batch_size=2, shuffle=False)))
    seen = []
    encoder = module.model.reward_encoder
    real = encoder.add_noise
    monkeypatch.setattr(
        encoder, "add_noise", lambda rewards, sigma: seen.append(sigma) or real(rewards, sigma)
    )
    module.train()
    module.stage1_losses(batch)
    module.eval()
    module.stage1_losses(batch)
    assert seen == [0.05, 0.0]
