"""The baseline planners (Transfuser, Hydra-MDP, DiffusionDrive, iPad) in FlowR2A's framework: built from the
composed config, trained on the shared data module, evaluated by the shared evaluation; their own parts
checked on hand-made inputs (Hydra-MDP's aggregation and imitation target, DiffusionDrive's anchors and its
winner-takes-all loss, iPad's refinement loss and online labels); FlowR2A-only overrides refused."""

from __future__ import annotations

import dataclasses
import math
import sys

import lightning as L
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from conftest import ROOT, TINY_RUN, composed

sys.path.insert(0, str(ROOT))
import train
from flowr2a.data.kmeans import kmeans_anchors
from flowr2a.evaluation.evaluate import evaluate_planner
from flowr2a.evaluation.latency import latency_breakdown
from flowr2a.models.diffusiondrive import (
    DiffusionDriveConfig,
    positive_modes,
    trajectory_losses,
)
from flowr2a.models.flowr2a import FlowR2A
from flowr2a.models.hydra_mdp import aggregate_scores, imitation_target
from flowr2a.models.ipad import IPadConfig, refinement_loss, winner_takes_all_l1
from flowr2a.reports.results import parameter_count
from flowr2a.sim.scorer import score
from flowr2a.training.online_labels import label_online
from flowr2a.training.planners import check_overrides, planner_class, planner_module

COMPONENTS = FlowR2A.LATENCY_STEPS  # the steps of the paper's Table 7 breakdown
BASELINES = ("transfuser", "hydra_mdp", "diffusiondrive", "ipad")
# 6 training logs: 24 scenes, enough human trajectories for DiffusionDrive's 20 anchors
BASELINE_TINY = [*TINY_RUN, "data.train.num_logs=6", "stages.stage2_epochs=0"]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """The tiny job with 6 training logs (a store of its own: the shared one has 12 training scenes, too few
    for 20 anchors), labeled once here, and its data module set up for a fit."""
    root = tmp_path_factory.mktemp("baselines")
    overrides = [f"data.root={root / 'data'}", *BASELINE_TINY]
    job, data, sampling, evaluation = train.build_data(composed(*overrides))
    data.prepare_data()
    data.setup("fit")
    return overrides, job, data, sampling, evaluation


def built(store, kind: str, *extra: str):
    """The module of `kind` as train.py builds it, with the data it takes at the start of a fit."""
    overrides, _, data, _, _ = store
    module = planner_module(composed(*overrides, f"model={kind}", *extra))
    module.attach_data(data, fit=True)
    return module


def first_batch(data, size: int) -> dict[str, torch.Tensor]:
    return next(iter(data.datasets["train"].loader(batch_size=size, shuffle=False)))


@pytest.mark.parametrize(
    "kind, count", [("transfuser", 1), ("hydra_mdp", 4), ("diffusiondrive", 20), ("ipad", 64)]
)
def test_outputs_have_the_contract_shapes_and_finite_losses(store, kind, count):
    _, _, data, sampling, _ = store  # TINY: sampling.num_proposals=4
    torch.manual_seed(0)
    module = built(store, kind)
    assert module.total_epochs == 1  # stages.stage1_epochs; stage 2 does not apply
    batch = first_batch(data, 3)
    losses = module.losses(batch)
    for name, value in losses.items():
        assert value.ndim == 0 and torch.isfinite(value), name
    assert losses["total"] > 0
    module.eval()
    features = module.model.encode_scene(batch)
    assert features.anchor.shape == (3, 8, 3)
    proposals, scores = module.model.propose(features, sampling, torch.Generator().manual_seed(0))
    assert proposals.shape == (3, count, 8, 3) and scores.shape == (3, count)
    assert torch.isfinite(proposals).all() and torch.isfinite(scores).all()


def test_hydra_mdp_proposals_are_the_top_entries_best_first_capped_at_the_vocabulary(store):
    _, _, data, sampling, _ = store
    module = built(store, "hydra_mdp").eval()
    batch = first_batch(data, 2)
    features = module.model.encode_scene(batch)
    proposals, scores = module.model.propose(features, sampling)
    everything = aggregate_scores(module.model.score_vocabulary(features), module.model.cfg.inference_weights)
    best = everything.argmax(-1)  # (B,)
    assert torch.equal(proposals[:, 0], module.model.vocabulary[best])
    assert torch.allclose(scores[:, 0], everything.max(-1).values)
    assert (scores[:, :-1] >= scores[:, 1:]).all()  # best first: selected@1 is the planner's pick
    many = sampling.__class__(num_proposals=10_000)
    assert module.model.propose(features, many)[0].shape == (2, 256, 8, 3)  # vocab.size=256


@pytest.mark.slow  # ~20 s per baseline
@pytest.mark.parametrize("kind", BASELINES)
def test_tiny_overfit(store, kind):
    """Two scenes, 100 Adam steps: the total loss and the planner's own loss fall far."""
    _, _, data, sampling, _ = store
    torch.manual_seed(0)
    # DiffusionDrive: the least truncated noise, so its regression floor (the noise itself) is low
    module = built(store, kind, *(["model.train_max_timestep=1"] if kind == "diffusiondrive" else []))
    batch = first_batch(data, 2)
    human = batch["target/human_poses"]
    optimiser = torch.optim.Adam(module.parameters(), lr=1e-3)
    module.train()
    history = []
    for _ in range(100):
        losses = module.losses(batch)
        optimiser.zero_grad()
        losses["total"].backward()
        optimiser.step()
        history.append({k: v.item() for k, v in losses.items()})
    final = {k: sum(h[k] for h in history[-5:]) / 5 for k in history[0]}
    assert final["total"] < 0.3 * history[0]["total"], (history[0]["total"], final["total"])
    if kind == "transfuser":
        module.eval()
        trajectory = module.model.propose(module.model.encode_scene(batch), sampling)[0][:, 0]  # (B, 8, 3)
        assert (trajectory - human).abs().mean() < 0.3 * history[0]["perception/imitation"]
        assert (trajectory[..., :2] - human[..., :2]).norm(dim=-1).mean() < 1.0  # m
    elif kind == "hydra_mdp":
        assert final["planner/total"] < 0.3 * history[0]["planner/total"]
        assert final["planner/imi"] < 0.1 * history[0]["planner/imi"]
    elif kind == "diffusiondrive":
        assert final["planner/regression"] < 0.7 * history[0]["planner/regression"]
        assert final["planner/classification"] < 0.5 * history[0]["planner/classification"]
    else:  # iPad: the refinement reaches the human (its scorer: the next test)
        assert final["planner/trajectory"] < 0.3 * history[0]["planner/trajectory"]


def test_ipad_scorer_learns_the_simulated_pdms_of_its_proposals(store):
    """The scorer alone trained on fixed proposals (the refinement's tokens computed once) and their
    simulated PDMS: its prediction approaches the simulated score, proposal by proposal."""
    _, _, data, _, _ = store
    torch.manual_seed(0)
    module = built(store, "ipad")
    batch = first_batch(data, 2)
    with torch.no_grad():
        poses, tokens = module.model.refine(module.model.encode_scene(batch))
    scenes = data.scenes("train", batch["scene_index"])
    target = label_online(scenes, poses[-1], data.scorer, names=("pdms",))["pdms"]  # (2, 64)
    assert target.std() > 0.1 and (target == 0).any()  # a spread of labels: some proposals fail

    def error() -> float:
        return (module.model.score(tokens)["pdms"].sigmoid() - target).abs().mean().item()

    before = error()
    optimiser = torch.optim.Adam(module.model.score_head.parameters(), lr=3e-3)
    for _ in range(300):
        loss = F.binary_cross_entropy_with_logits(module.model.score(tokens)["pdms"], target)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert error() < 0.5 * before, before


# ------------------------------------------------------------------------------------ overrides, kinds
@pytest.mark.parametrize(
    "kind, override",
    [
        ("transfuser", "reward=score_only"),
        ("hydra_mdp", "sampling.cfg_scale=3"),
        ("diffusiondrive", "+stages.stage2_epochs=0"),
        ("transfuser", "sigma=0.1"),
        ("hydra_mdp", "model.reward_encoder.keep_all=1"),
    ],
)
def test_a_flowr2a_only_override_is_refused_for_a_baseline(kind, override):
    if override.startswith("model.reward_encoder"):  # not in a baseline's model node: an unknown key
        with pytest.raises(ValueError, match="unknown keys \\['reward_encoder'\\] in model"):
            planner_module(composed(f"model={kind}", f"+{override}"))
        return
    message = f"{override} is a FlowR2A knob; model.kind={kind} does not read it"
    with pytest.raises(ValueError, match=message.replace("+", "\\+")):
        check_overrides(kind, [f"model={kind}", "sampling.num_proposals=8", override])


def test_shared_overrides_pass_and_flowr2a_takes_its_own():
    shared = ["sampling.num_proposals=8", "stages.stage1_epochs=3", "losses.perception.bev=10", "optim.lr=0.002",
              "model.inference_weights.ep_v1=3", "vocab.size=512", "seed=1"]  # fmt: skip
    for kind in BASELINES:
        check_overrides(kind, shared)
    check_overrides("flowr2a", ["reward=score_only", "sampling.cfg_scale=3", "stages.stage2_epochs=2"])


def test_an_unknown_kind_names_the_allowed_kinds():
    with pytest.raises(
        ValueError, match="model.kind='vadv2'; allowed: .*diffusiondrive.*hydra_mdp.*transfuser"
    ):
        planner_module(composed("model=transfuser", "model.kind=vadv2"))
    with pytest.raises(ValueError, match="allowed"):
        check_overrides("vadv2", [])


# --------------------------------------------------------------------------------------- Hydra-MDP
def test_hydra_mdp_aggregation_follows_the_weights():
    # three entries: 0 imitates best but leaves the road, 1 is safe and slow, 2 is fast but collides
    logit = lambda *p: torch.logit(torch.tensor([p]))
    logits = {
        "imi": torch.tensor([[4.0, 0.0, 0.0]]),
        "nc_v1": logit(0.99, 0.99, 1e-6),
        "dac": logit(1e-6, 0.99, 0.99),
        "ep_v1": logit(0.9, 0.3, 0.99),
        "ttc_v1": logit(0.9, 0.9, 0.9),
    }
    imitation_only = {"imi": 1.0}
    assert aggregate_scores(logits, imitation_only).argmax().item() == 0
    pdms_like = {"imi": 0.05, "nc_v1": 0.5, "dac": 0.5, "average": 8.0, "ep_v1": 5.0, "ttc_v1": 5.0}
    scores = aggregate_scores(logits, pdms_like)
    expected = []
    for v in range(3):
        p = {k: torch.sigmoid(logits[k][0, v]).item() for k in ("nc_v1", "dac", "ep_v1", "ttc_v1")}
        imi = torch.log_softmax(logits["imi"][0], 0)[v].item()
        expected.append(0.05 * imi + 0.5 * math.log(p["nc_v1"]) + 0.5 * math.log(p["dac"])
                        + 8.0 * math.log(5 * p["ep_v1"] + 5 * p["ttc_v1"]))  # fmt: skip
    assert np.allclose(scores[0].numpy(), expected, atol=1e-5)
    assert scores.argmax().item() == 1
    progress_only = {"average": 1.0, "ep_v1": 1.0}  # no gates: the fast colliding entry
    assert aggregate_scores(logits, progress_only).argmax().item() == 2


def test_hydra_mdp_inference_weights_are_checked_and_applied_to_a_trained_model(store):
    module = built(store, "hydra_mdp")
    with pytest.raises(ValueError, match="allowed \\(the trained heads\\)"):
        module.apply_inference_knobs({"inference_weights": {"lk": 1.0}})  # no lk head
    with pytest.raises(ValueError, match="average"):
        module.apply_inference_knobs({"inference_weights": {"average": 1.0, "dac": 1.0}})
    module.apply_inference_knobs({"inference_weights": {"imi": 1, "dac": 2}})
    assert module.model.cfg.inference_weights == {"imi": 1.0, "dac": 2.0}


def test_hydra_mdp_imitation_target_is_a_softmax_of_the_squared_distance():
    generator = torch.Generator().manual_seed(0)
    vocabulary = torch.randn(5, 8, 3, generator=generator)
    human = (vocabulary[3] + 0.1 * torch.randn(8, 3, generator=generator))[None]  # (1, 8, 3), near entry 3
    target = imitation_target(vocabulary, human, temperature=0.5)
    d2 = ((vocabulary.numpy() - human.numpy()) ** 2).reshape(5, -1).sum(-1)
    expected = np.exp(-d2 / 0.5) / np.exp(-d2 / 0.5).sum()
    assert target.shape == (1, 5) and np.allclose(target[0].numpy(), expected, atol=1e-6)
    assert target.argmax().item() == 3 and target[0, 3] > 0.99  # sigma = 0.5: close to one-hot


# ----------------------------------------------------------------------------------- DiffusionDrive
def test_diffusiondrive_anchors_are_kmeans_centres_of_the_training_humans(store):
    _, _, data, _, _ = store
    module = built(store, "diffusiondrive")
    anchors = module.model.anchors.numpy()
    humans = data.human_trajectories("train")  # (24, 8, 3)
    assert anchors.shape == (20, 8, 3) and bool(module.model.anchors_set)
    assert np.array_equal(anchors, kmeans_anchors(humans, 20, 30, 0))
    # a k-means fixed point: every anchor's xy is the mean of the human trajectories nearest to it
    distance = ((humans[:, None, :, :2] - anchors[None, :, :, :2]) ** 2).sum(axis=(-1, -2))  # (N, 20)
    nearest = distance.argmin(axis=1)
    for k in range(20):
        assert np.allclose(anchors[k, :, :2], humans[nearest == k, :, :2].mean(axis=0), atol=1e-4), k
    with pytest.raises(ValueError, match="num_anchors=30 k-means anchors need at least 30"):
        kmeans_anchors(humans, 30, 30, 0)


def test_diffusiondrive_winner_takes_all_picks_the_mode_nearest_the_human():
    cfg = DiffusionDriveConfig()
    t = torch.arange(1, 9) * 0.5  # (8,) s
    speeds = torch.tensor([0.0, 5.0, 10.0, 15.0])
    anchors = torch.zeros(4, 8, 3)
    anchors[..., 0] = speeds[:, None] * t  # straight at 0, 5, 10, 15 m/s
    human = torch.zeros(1, 8, 3)
    human[..., 0], human[..., 1] = 9.0 * t, 0.3  # closest to the 10 m/s anchor
    assert positive_modes(anchors, human).tolist() == [2]
    poses = anchors[None].clone() + 5.0  # every mode wrong ...
    poses[0, 2] = human[0]  # ... but the positive one
    logits = torch.tensor([[-5.0, -5.0, 5.0, -5.0]])
    exact = trajectory_losses([(poses, logits), (poses, logits)], anchors, human, cfg)
    assert exact["regression"].item() == 0.0  # the other modes' regression does not count
    moved = poses.clone()
    moved[0, 1] = human[0]  # right trajectory on a negative mode: the positive mode is still wrong
    moved[0, 2] = anchors[2] + 5.0
    assert trajectory_losses([(moved, logits)], anchors, human, cfg)["regression"].item() == pytest.approx(
        (moved[0, 2] - human[0]).abs().mean().item()
    )
    wrong_class = trajectory_losses([(poses, logits.flip(-1))], anchors, human, cfg)
    assert wrong_class["classification"] > 10 * exact["classification"] / 2  # per layer: exact sums 2 layers


# --------------------------------------------------------------------------------------------- iPad
def test_ipad_refinement_loss_is_the_decayed_sum_of_winner_takes_all_l1():
    human = torch.zeros(1, 8, 3)
    proposals = torch.stack([torch.full((8, 3), 2.0), torch.full((8, 3), 0.5), torch.full((8, 3), -1.0)])[
        None
    ]
    assert winner_takes_all_l1(proposals, human).item() == pytest.approx(0.5)  # the nearest one only
    later = proposals * 0.5  # the next iteration: nearest at 0.25
    assert refinement_loss([proposals, later], human, decay=0.1).item() == pytest.approx(0.1 * 0.5 + 0.25)
    assert refinement_loss([later, proposals], human, decay=0.1).item() == pytest.approx(0.1 * 0.25 + 0.5)
    with pytest.raises(ValueError, match="score_target / sub_scores name \\['speed'\\]; allowed"):
        IPadConfig(score_target="speed")
    assert [IPadConfig(online_label_fraction=f).labeled_scenes(16) for f in (0.01, 0.25, 1.0)] == [1, 4, 16]
    with pytest.raises(ValueError, match="online_label_fraction=0.0 must be in"):
        IPadConfig(online_label_fraction=0.0)


def test_ipad_labels_are_the_scorer_on_its_own_final_proposals(store, monkeypatch):
    """Of a batch of 4, online_label_fraction 0.5 simulates the first 2 scenes; the WTA loss sees all 4."""
    _, _, data, _, _ = store
    module = built(store, "ipad", "model.online_label_fraction=0.5")
    batch = first_batch(data, 4)
    seen = {}
    original = module.model.losses

    def spy(poses, logits, labels, human):
        seen.update(poses=poses, labels=labels)
        return original(poses, logits, labels, human)

    monkeypatch.setattr(module.model, "losses", spy)
    losses = module.losses(batch, "train")
    assert len(seen["poses"]) == 1 + module.model.cfg.iterations  # the initial decode, then each pass
    assert seen["poses"][-1].shape[0] == 4 and seen["labels"]["pdms"].shape == (2, 64)
    for b, scene in enumerate(data.scenes("train", batch["scene_index"][:2])):
        expected = score(scene, seen["poses"][-1][b].detach().double().numpy(), data.scorer)
        assert np.allclose(seen["labels"]["pdms"][b].numpy(), expected.pdms, atol=1e-6)
        assert np.array_equal(seen["labels"]["ego_area"][b].numpy(), expected.ego_area.astype(np.float32))
    assert losses["planner/sub_scores"] > 0 and module.model.cfg.sub_score_weight == 0.0
    total = losses["planner/trajectory"] + losses["planner/score"] + 2.0 * losses["planner/ego_area"]
    assert losses["planner/total"].item() == pytest.approx(total.item(), rel=1e-6)


def test_ipad_needs_its_data_module_for_the_online_labels(store):
    overrides, _, data, _, _ = store
    module = planner_module(composed(*overrides, "model=ipad"))
    with pytest.raises(RuntimeError, match="labels its proposals online"):
        module.losses(first_batch(data, 1), "train")


# ------------------------------------------------------------------- fit, checkpoint, evaluation, latency
@pytest.mark.parametrize("kind", ["hydra_mdp", "diffusiondrive", "ipad"])
def test_fit_saves_the_data_it_took_in_the_checkpoint(store, kind, tmp_path):
    """iPad takes no data into the model (it labels online, train and val scenes); its checkpoint reloads."""
    overrides, _job, data, sampling, _evaluation = store
    module = planner_module(composed(*overrides, f"model={kind}"))
    trainer = L.Trainer(max_epochs=module.total_epochs, limit_train_batches=2, limit_val_batches=1, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                        reload_dataloaders_every_n_epochs=1)  # fmt: skip
    trainer.fit(module, datamodule=data)
    assert trainer.current_epoch == 1 and trainer.global_step == 2
    trainer.save_checkpoint(tmp_path / "last.ckpt")
    loaded = planner_class(kind).load_from_checkpoint(tmp_path / "last.ckpt", map_location="cpu")
    trainable = sum(p.numel() for p in module.parameters())  # the report's cost table counts the same
    assert parameter_count(str(tmp_path / "last.ckpt"), kind) == trainable
    if kind != "ipad":
        buffer = "vocabulary" if kind == "hydra_mdp" else "anchors"
        assert torch.equal(getattr(loaded.model, buffer), getattr(module.model, buffer))
        expected = (
            data.vocabulary_poses()
            if kind == "hydra_mdp"
            else kmeans_anchors(data.human_trajectories(), 20, 30, 0)
        )
        assert np.array_equal(getattr(loaded.model, buffer).numpy(), expected)
    batch = first_batch(data, 2)
    loaded.eval(), module.eval()
    a = loaded.model.propose(loaded.model.encode_scene(batch), sampling, torch.Generator().manual_seed(1))
    b = module.model.propose(module.model.encode_scene(batch), sampling, torch.Generator().manual_seed(1))
    assert all(torch.allclose(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize(
    "kind, steps",
    [("transfuser", ("perception", "selection")), ("hydra_mdp", ("perception", "scorer")),
     ("diffusiondrive", ("perception", "denoising")), ("ipad", ("perception", "refinement"))],
)  # fmt: skip
def test_evaluation_scores_each_baseline_and_times_its_own_steps(store, kind, steps):
    _overrides, job, data, sampling, evaluation = store
    module = built(store, kind)
    cfg = dataclasses.replace(evaluation, batch_size=4, proposal_counts=(1, 4), latency_scenes=1)
    metrics = evaluate_planner(module.model, data.datasets["test"], sampling, cfg, job.sim, 0)
    assert metrics["scenes"] == 4
    one = ("selected@1/pdms",) if kind != "transfuser" else ()  # one proposal: selected@1 is selected@all
    for key in ("selected@all/pdms", *one, "oracle/pdms", "anchor/pdms"):
        assert 0 <= metrics[key] <= 1, key
    assert metrics["oracle/pdms"] >= metrics["selected@all/pdms"]
    if kind == "transfuser":  # its one proposal is the imitation trajectory
        assert metrics["selected@all/pdms"] == metrics["anchor/pdms"]
    latency = sorted(k for k in metrics if k.startswith("latency/") and k.endswith("_ms"))
    assert latency == sorted([f"latency/{s}_ms" for s in steps] + ["latency/total_ms"])
    assert metrics["latency/total_ms"] == pytest.approx(
        sum(metrics[f"latency/{s}_ms"] for s in steps), rel=1e-6
    )


def test_flowr2a_latency_keeps_its_components(store):
    overrides, _, data, sampling, _ = store
    module = planner_module(composed(*overrides))
    assert module.total_epochs == module.stages.total_epochs
    out = latency_breakdown(module.model.eval(), first_batch(data, 1), sampling)
    assert tuple(out) == (*COMPONENTS, "total")
    assert out["total"] == pytest.approx(sum(out[c] for c in COMPONENTS))
