"""The training entry point: bad input fails before any work, and a tiny end-to-end train + evaluate run
writes finite metrics into its record."""

from __future__ import annotations

import csv
import json
import math
import sys

import numpy as np
import pytest
import torch
from conftest import ROOT, TINY_RUN, composed, run_script

sys.path.insert(0, str(ROOT))  # the entry point lives at the repository root
import train


@pytest.mark.parametrize(
    "override, message",
    [
        ("sigma=-0.1", "sigma=-0.1 must be >= 0"),
        ("sampling.s_min=0.95", "s_min"),
        ("sampling.t_max=1.5", "t_max"),
        ("sampling.num_proposals=0", "num_proposals"),
        ("sampling.num_steps=0", "num_steps"),
        ("+trainer.max_epochs=3", "stages.stage1_epochs"),
        ("model.selector.stage2_heads=false", "stage2_heads"),
        ("stages.stage2_epochs=-1", "stage2_epochs"),
        ("evaluation.split=holdout", "evaluation.split"),
        ("sampling.guided_rewards=[nc,dac]", r"names \['dac'\], not in reward variant 'per_timestep'"),
        ("stage2_sampling.guided_rewards=[ttc]", r"stage2_sampling.guided_rewards=\['ttc'\] names"),
        ("reward.specs.0.target=null", r"guides \['nc'\], which declare no target"),
        ("reward.specs.0.target=0.7", r"reward spec 'nc': target=0.7; allowed: k / 2"),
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


def test_tiny_end_to_end_run_writes_finite_metrics(tiny_run):
    record = json.loads((tiny_run.run_dir / "run.json").read_text())
    assert record["status"] == "done" and record["training"]["status"] == "trained"
    metrics = record["metrics"]
    assert metrics["scenes"] == 4
    for key in ("selected@all/pdms", "selected@1/epdms", "anchor/pdms", "proposals/pdms_std", "oracle/pdms"):
        assert math.isfinite(metrics[key]) and 0 <= metrics[key] <= 1, key
    assert metrics["oracle/pdms"] >= metrics["selected@all/pdms"] >= 0
    for component in ("perception", "reward_encoder", "denoising", "selector"):  # Table 7, per scene
        assert 0 < metrics[f"latency/{component}_ms"] < metrics["latency/total_ms"], component
    assert record["config"]["sigma"] == 0.05
    with np.load(tiny_run.run_dir / record["scene_metrics"]) as scenes:  # per-scene metrics beside the record
        assert scenes["scene_index"].tolist() == [0, 1, 2, 3]
        assert float(scenes["selected@all/pdms"].mean()) == pytest.approx(metrics["selected@all/pdms"], abs=1e-6)
    (log,) = (tiny_run.run_dir / "logs").glob("**/metrics.csv")  # stage 1's condition use, per validation
    rows = [row for row in csv.DictReader(log.open()) if row.get("val/decoder/condition_gain")]
    given, null = float(rows[0]["val/decoder/flow_given_r"]), float(rows[0]["val/decoder/flow_null_r"])
    assert given > 0 and null > 0
    assert float(rows[0]["val/decoder/condition_gain"]) == pytest.approx(1 - given / null, rel=1e-4)


def test_resume_continues_from_the_checkpoint_into_stage_2(tiny_run, tmp_path):
    """The tiny run did stage 1 (epoch 0) and stage 2 (epoch 1); resuming with one more stage-2 epoch
    continues the same run, and stage 2 changes the selector only."""
    checkpoint = tiny_run.checkpoint
    before = torch.load(checkpoint, weights_only=False)
    second = tmp_path / "second"
    result = run_script("train.py", f"data.root={tiny_run.data}", *TINY_RUN, f"hydra.run.dir={second}",
                        f"tracking.root={tmp_path / 'runs'}",
                        f"resume={checkpoint}", "stages.stage2_epochs=2", "sampling.num_proposals=1", "evaluation.proposal_counts=[1]")  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    after = torch.load(second / "checkpoints" / "last.ckpt", weights_only=False)
    # 12 training scenes in batches of 4: a stage-1 epoch is 3 steps, a stage-2 epoch (6 scenes) 2 steps.
    assert before["global_step"] == 3 + 2
    assert after["epoch"] == 2 and after["global_step"] == 3 + 2 + 2  # one more epoch, not three
    assert after["hyper_parameters"]["sigma"] == 0.05  # the config travels inside the checkpoint
    changed = {
        name.split(".")[1]
        for name, value in after["state_dict"].items()
        if value.is_floating_point() and not torch.equal(value, before["state_dict"][name])
    }
    assert changed == {"selector"}


def test_stage2_labels_proposals_online(tiny_data):
    """Stage 2's loss reads labels made by our scorer for the decoder's proposals and the vocabulary draws."""
    from flowr2a.sim.scene_pool import ScenePool
    from flowr2a.sim.scorer import score
    from flowr2a.training.online_labels import label_online

    job, data, _, _ = train.build_data(composed(f"data.root={tiny_data}", *TINY_RUN))
    data.setup("fit")
    # (2, 5, 8, 3): the first five vocabulary entries, in both scenes
    trajectories = torch.as_tensor(data.datasets["train"].vocab_poses[None, :5]).repeat(2, 1, 1, 1)
    pool = ScenePool(2)  # the pool's labels are the in-process ones
    labels = label_online(data.scenes("train", [2, 3]), trajectories, data.scorer, pool)
    pool.close()
    expected = score(data.datasets["train"].split.scene(2), trajectories[0].double().numpy(), job.sim)
    assert labels["ttc_time"].shape == (2, 5, 40) and labels["ego_area"].shape == (2, 5, 8, 2)
    for name in ("nc", "dac", "ep", "hc", "ttc_time"):
        assert labels[name][0].tolist() == getattr(expected, name).astype("float32").tolist(), name
    assert labels["ego_area"][0].bool().tolist() == expected.ego_area.tolist()


def test_evaluate_reuses_the_checkpoint_with_other_inference_knobs(tiny_run, tmp_path):
    base = [f"data.root={tiny_run.data}", *TINY_RUN, f"checkpoint={tiny_run.checkpoint}"]
    out = tmp_path / "eval"
    result = run_script(
        "evaluate.py", *base, "sampling.num_proposals=2", "evaluation.proposal_counts=[1]", "sampling.cfg_scale=1", f"hydra.run.dir={out}"
    )
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert math.isfinite(metrics["selected@all/pdms"])
    wrong = run_script("evaluate.py", *base, "reward=score_only", f"hydra.run.dir={tmp_path / 'wrong'}")
    assert wrong.returncode != 0 and "was trained with reward=" in wrong.stderr
    assert "(reward.name: 'per_timestep' in the checkpoint, 'score_only' here)" in wrong.stderr
    other_vocab = run_script(
        "evaluate.py", *base, "vocab.size=300", f"hydra.run.dir={tmp_path / 'wrong_vocab'}"
    )
    assert other_vocab.returncode != 0 and "was trained with vocab=" in other_vocab.stderr
    assert not (tmp_path / "wrong_vocab" / "metrics.json").exists()


def test_reward_noise_only_in_training(tiny_data, monkeypatch):
    from flowr2a.data.pipeline import open_store_split

    cfg = composed(f"data.root={tiny_data}", *TINY_RUN)
    job, module, data, _, _ = train.build(cfg)
    split, vocab = open_store_split(job, data.vocab_cfg, "train")
    from flowr2a.data.dataset import DenseRewardDataset

    batch = next(iter(DenseRewardDataset(split, vocab, data.pair_draws).loader(batch_size=2, shuffle=False)))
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


def test_whole_model_overfits_a_tiny_batch(tiny_data):
    """Two scenes, no reward noise or condition dropout: 150 Adam steps cut the stage-1 loss (and the flow
    loss alone) by more than an order of magnitude."""
    torch.manual_seed(0)
    deterministic = ["sigma=0", "model.reward_encoder.keep_all=1.0", "model.reward_encoder.drop_all=0.0",
                     "model.reward_encoder.drop_each=0.0", "model.decoder.agent_dropout=0.0"]  # fmt: skip
    _, module, data, _, _ = train.build(composed(f"data.root={tiny_data}", *TINY_RUN, *deterministic))
    data.setup("fit")
    batch = next(iter(data.datasets["train"].loader(batch_size=2, shuffle=False)))
    optimiser = torch.optim.Adam(module.parameters(), lr=1e-3)
    module.train()
    history = []
    for _ in range(150):
        losses = module.stage1_losses(batch)
        optimiser.zero_grad()
        losses["total"].backward()
        optimiser.step()
        history.append({k: losses[k].item() for k in ("total", "decoder/flow")})
    for key in ("total", "decoder/flow"):
        final = sum(h[key] for h in history[-5:]) / 5
        assert final < history[0][key] / 10, (key, history[0][key], final)


@pytest.mark.parametrize("kind, written", [("csv", "metrics.csv"), ("tensorboard", "events.out.tfevents.*")])
def test_each_logger_writes_its_files(kind, written, tmp_path):
    logger = train.logger_for(composed(f"logger={kind}"), tmp_path)
    logger.log_metrics({"train_loss": 1.5}, step=0)
    logger.finalize("success")
    assert list(tmp_path.rglob(written)), sorted(tmp_path.rglob("*"))
