import math
from pathlib import Path

import pytest
import torch
import yaml
from conftest import composed

from flowr2a.config_utils import from_dict, plain
from flowr2a.models.reward_encoder import RewardEncoder, RewardEncoderConfig, RewardSpec, RewardVariant
from flowr2a.training.planners import planner_module

CONF = Path(__file__).resolve().parents[1] / "conf"
VARIANTS = ("score_only", "sub_rewards", "per_timestep")
SMALL = RewardEncoderConfig(embed_dim=8, cond_dim=12, continuous_hidden=16, array_hidden=16)


def load_variant(name: str) -> RewardVariant:
    """conf/reward/<name>.yaml as train.py composes it (its targets interpolate the simulator's config)."""
    return RewardVariant.from_dict(plain(composed(f"reward={name}"), "reward"))


def encoder(name: str = "per_timestep", cfg: RewardEncoderConfig = SMALL) -> RewardEncoder:
    torch.manual_seed(0)
    return RewardEncoder(load_variant(name), cfg)


def random_rewards(variant: RewardVariant, batch=(3, 5), seed=0) -> dict[str, torch.Tensor]:
    """Valid rewards as the dataset yields them: classes as floats k / (C - 1), bool ego_area, seconds."""
    g = torch.Generator().manual_seed(seed)
    out = {}
    for spec in variant.specs:
        if spec.kind == "discrete":
            out[spec.name] = torch.randint(0, spec.num_classes, batch, generator=g) / (spec.num_classes - 1)
        elif spec.kind == "continuous":
            out[spec.name] = torch.rand(batch, generator=g)
        elif spec.name == "ego_area":
            out[spec.name] = torch.rand((*batch, *spec.shape), generator=g) < 0.2
        else:
            out[spec.name] = 1.5 * torch.rand((*batch, *spec.shape), generator=g)
    return out


@pytest.mark.parametrize("name", VARIANTS)
def test_yaml_variants_build_and_give_condition_vectors(name):
    enc = encoder(name)
    rewards = random_rewards(enc.variant)
    cond = enc(rewards, enc.sample_drop_mask((3, 5)))
    assert cond.shape == (3, 5, SMALL.cond_dim)
    assert torch.isfinite(cond).all()
    assert enc.embed(rewards).shape == (3, 5, len(enc.variant.specs), SMALL.embed_dim)


def test_variant_contents_follow_the_paper():
    sub, per = load_variant("sub_rewards"), load_variant("per_timestep")
    assert load_variant("score_only").names == ("pdm_score",)
    assert set(sub.names) == {"nc", "dac", "ddc", "tlc", "ep_safe", "ttc", "lk", "hc", "pdm_score"}
    assert set(per.names) == set(sub.names) - {"dac", "ttc"} | {"ego_area", "ttc_time"}
    specs = {s.name: s for s in per.specs}
    assert specs["ego_area"].shape == (8, 2) and specs["ttc_time"].shape == (40,)
    assert {s.name for s in per.specs if s.noise} == {"ep_safe", "pdm_score"}
    assert {s.name: s.num_classes for s in sub.specs if s.kind == "discrete"} == {
        "nc": 3, "dac": 2, "ddc": 3, "tlc": 2, "ttc": 2, "lk": 2, "hc": 2,
    }  # fmt: skip


def test_default_config_yaml_builds_the_reference_sizes():
    cfg = from_dict(
        RewardEncoderConfig, yaml.safe_load((CONF / "model/paper.yaml").read_text())["reward_encoder"], "re"
    )
    assert cfg == RewardEncoderConfig()
    enc = RewardEncoder(load_variant("per_timestep"), cfg)
    assert enc.fusion[0].in_features == enc.fusion[0].out_features == 9 * 256
    assert enc(random_rewards(enc.variant, batch=(2,))).shape == (2, 256)


def test_null_tokens_replace_embeddings_exactly_where_masked():
    enc = encoder()
    rewards = random_rewards(enc.variant)
    mask = torch.rand(3, 5, len(enc.names), generator=torch.Generator().manual_seed(1)) < 0.5
    emb = enc.embed(rewards)  # (B, n, R, E)
    for k, name in enumerate(enc.names):
        assert torch.equal(emb[..., k, :], enc.embedders[name](rewards[name]))
    mixed = torch.where(mask[..., None], enc.null, emb)
    assert torch.equal(mixed[mask], enc.null.expand_as(emb)[mask])
    assert torch.equal(mixed[~mask], emb[~mask])
    assert torch.equal(enc(rewards, mask), enc.fusion(mixed.flatten(-2)))
    # an all-null sample does not depend on its rewards; a kept one does
    all_null = enc.null_mask_for([], (3, 5))
    other = random_rewards(enc.variant, seed=7)
    assert torch.equal(enc(rewards, all_null), enc(other, all_null))
    assert not torch.allclose(enc(rewards), enc(other))


def test_null_mask_for_keeps_only_the_named_rewards():
    enc = encoder()
    keep = {"nc", "hc", "pdm_score", "ttc_time", "ego_area"}  # the CFG r_high of the reference
    mask = enc.null_mask_for(keep, (4,))
    assert mask.shape == (4, 9) and mask.dtype == torch.bool
    assert [n for n, m in zip(enc.names, mask[0].tolist()) if m] == ["ddc", "tlc", "ep_safe", "lk"]
    with pytest.raises(ValueError, match="'dac'"):
        enc.null_mask_for({"dac"})


def test_drop_schedule_frequencies():
    enc = encoder()
    num, draws = len(enc.names), 200_000
    mask = enc.sample_drop_mask((draws,), generator=torch.Generator().manual_seed(0))
    assert mask.shape == (draws, num) and mask.dtype == torch.bool
    dropped = mask.sum(-1)
    partial = SMALL.drop_each * 0.5**num  # partial mode with all or nothing dropped
    tol = 5e-3  # > 4 standard errors at 200k draws
    assert abs((dropped == 0).float().mean() - (SMALL.keep_all + partial)) < tol
    assert abs((dropped == num).float().mean() - (SMALL.drop_all + partial)) < tol
    for k in (1, 4, 8):
        assert abs((dropped == k).float().mean() - SMALL.drop_each * math.comb(num, k) * 0.5**num) < tol
    marginal = SMALL.drop_all + SMALL.drop_each * SMALL.drop_each_p
    assert (mask.float().mean(0) - marginal).abs().max() < tol


def test_drop_schedule_is_reproducible_with_a_generator():
    enc = encoder()
    a = enc.sample_drop_mask((6, 20), generator=torch.Generator().manual_seed(3))
    b = enc.sample_drop_mask((6, 20), generator=torch.Generator().manual_seed(3))
    assert torch.equal(a, b)


def test_discrete_index_mapping():
    nc = RewardSpec(name="nc", kind="discrete", num_classes=3)
    assert nc.to_index(torch.tensor([0.0, 0.5, 1.0])).tolist() == [0, 1, 2]
    dac = RewardSpec(name="dac", kind="discrete", num_classes=2)
    assert dac.to_index(torch.tensor([0.0, 1.0])).tolist() == [0, 1]
    enc = encoder("sub_rewards")
    rewards = random_rewards(enc.variant)
    rewards["nc"] = torch.full((3, 5), 0.5)
    assert torch.equal(enc.embed(rewards)[..., 0, :], enc.embedders["nc"].table.weight[1].expand(3, 5, -1))
    rewards["nc"] = torch.full((3, 5), 0.3)  # off the {0, 0.5, 1} grid
    with pytest.raises(ValueError, match="'nc'.*0.3"):
        enc(rewards)


def test_noise_only_on_noise_rewards_and_only_when_sigma_positive():
    enc = encoder()
    rewards = random_rewards(enc.variant)
    noisy = enc.add_noise(rewards, 0.05, generator=torch.Generator().manual_seed(0))
    assert noisy is not rewards
    for spec in enc.variant.specs:
        same = torch.equal(noisy[spec.name], rewards[spec.name])
        assert same != spec.noise, spec.name
        if spec.noise:
            assert noisy[spec.name].min() >= 0 and noisy[spec.name].max() <= 1
            assert (noisy[spec.name] - rewards[spec.name]).abs().max() < 0.05 * 6
    clean = enc.add_noise(rewards, 0.0)
    assert all(torch.equal(clean[n], rewards[n]) for n in rewards)
    with pytest.raises(ValueError, match="sigma=-0.1"):
        enc.add_noise(rewards, -0.1)


def test_noise_is_clipped_to_the_unit_interval():
    enc = encoder("score_only")
    noisy = enc.add_noise({"pdm_score": torch.ones(1000)}, 0.5, generator=torch.Generator().manual_seed(0))
    assert noisy["pdm_score"].max() == 1.0 and noisy["pdm_score"].min() >= 0.0


def test_spec_and_variant_errors_name_the_bad_value():
    with pytest.raises(ValueError, match="kind='ordinal'"):
        RewardVariant.from_dict({"name": "x", "specs": [{"name": "nc", "kind": "ordinal"}]})
    with pytest.raises(ValueError, match="unknown keys \\['classes'\\]"):
        RewardVariant.from_dict({"name": "x", "specs": [{"name": "nc", "kind": "discrete", "classes": 3}]})
    with pytest.raises(ValueError, match="'extra'"):
        RewardVariant.from_dict({"name": "x", "specs": [], "extra": 1})
    with pytest.raises(ValueError, match="\\['nc'\\] more than once"):
        spec = {"name": "nc", "kind": "discrete", "num_classes": 3}
        RewardVariant.from_dict({"name": "x", "specs": [spec, spec]})
    with pytest.raises(ValueError, match="noise=true"):
        RewardSpec(name="nc", kind="discrete", num_classes=3, noise=True)
    with pytest.raises(ValueError, match="num_classes=None"):
        RewardSpec(name="nc", kind="discrete")
    with pytest.raises(ValueError, match="shape=\\[\\]"):
        RewardSpec(name="ttc_time", kind="array")


def test_a_bad_guidance_target_names_the_value_and_what_is_allowed():
    with pytest.raises(ValueError, match=r"target=0.7; allowed: k / 2"):
        RewardSpec(name="nc", kind="discrete", num_classes=3, target=0.7)
    with pytest.raises(ValueError, match=r"target=1.5; allowed: a number in \[0, 1\], 'sampled'"):
        RewardSpec(name="ep_safe", kind="continuous", target=1.5)
    with pytest.raises(ValueError, match="target='sampled'; allowed: k / 1"):
        RewardSpec(name="hc", kind="discrete", num_classes=2, target="sampled")
    with pytest.raises(ValueError, match="target='best'; allowed: a finite number"):
        RewardSpec(name="ttc_time", kind="array", shape=(40,), target="best")
    with pytest.raises(ValueError, match="target=True"):
        RewardSpec(name="hc", kind="discrete", num_classes=2, target=True)
    assert (
        RewardSpec(name="nc", kind="discrete", num_classes=3, target=1).target == 1.0
    )  # one spec, one fingerprint
    with pytest.raises(ValueError, match=r"guided=\['hc'\] names \['hc'\], not in reward variant 'x'"):
        RewardVariant.from_dict({"name": "x", "specs": [{"name": "nc", "kind": "discrete", "num_classes": 3}],
                                 "guided": ["hc"]})  # fmt: skip


@pytest.mark.parametrize("name", VARIANTS)
def test_each_variant_guides_the_papers_subset_at_the_best_values(name):
    """r_high per variant: the paper's subset mapped onto the variant, every guided reward at its best value
    (NC, HC, DAC, DDC, TTC at the top class, ego_area clear, ttc_time at the simulator's cap), the score sampled."""
    variant = load_variant(name)
    expected = {
        "score_only": ["pdm_score"],
        "sub_rewards": ["nc", "dac", "ddc", "ttc", "hc", "pdm_score"],
        "per_timestep": ["nc", "hc", "pdm_score", "ttc_time", "ego_area"],
    }[name]
    assert list(variant.guided) == expected
    best = {"ego_area": 0.0, "ttc_time": 1.5, "pdm_score": "sampled"}
    for spec in variant.specs:
        assert spec.target == best.get(spec.name, 1.0), spec.name
    assert list(composed(f"reward={name}").sampling.guided_rewards) == expected


@pytest.mark.parametrize("name", VARIANTS)
def test_r_high_asks_each_guided_reward_for_its_target_and_nulls_the_others(name):
    model = planner_module(composed(f"reward={name}")).model
    variant = model.variant
    target_score = torch.tensor([[0.91, 0.97, 1.0], [0.5, 0.6, 0.7]])  # (B, N)
    values, null_mask = model.guided_rewards(target_score, variant.guided)
    assert null_mask.shape == (2, 3, len(variant.names))
    for k, spec in enumerate(variant.specs):
        assert bool(null_mask[..., k].all()) is (spec.name not in variant.guided), spec.name
        assert values[spec.name].shape == (2, 3, *spec.shape)
        expected = target_score if spec.target == "sampled" else torch.full((2, 3), spec.target)  # (B, N)
        flat = values[spec.name].reshape(2, 3, -1)  # (B, N, prod(shape))
        assert torch.equal(flat, expected[..., None].expand_as(flat)), spec.name
    if name == "sub_rewards":  # the reward the old r_high asked at its worst value (0) now asks for the best
        assert values["dac"].unique().tolist() == [1.0] and values["ttc"].unique().tolist() == [1.0]
    with pytest.raises(ValueError, match="not in reward variant"):
        model.guided_rewards(target_score, ("nc", "ttc_time", "dac", "pdm_score"))


def test_config_probabilities_are_validated():
    with pytest.raises(ValueError, match="must sum to 1"):
        RewardEncoderConfig(keep_all=0.5, drop_all=0.2, drop_each=0.4)
    with pytest.raises(ValueError, match="drop_each_p=1.5"):
        RewardEncoderConfig(drop_each_p=1.5)
    with pytest.raises(ValueError, match="drop_all=-0.1"):
        RewardEncoderConfig(keep_all=0.7, drop_all=-0.1, drop_each=0.4)


def test_missing_or_misshapen_reward_is_an_error_naming_it():
    enc = encoder()
    rewards = random_rewards(enc.variant)
    del rewards["ttc_time"]
    with pytest.raises(KeyError, match="'ttc_time'.*'per_timestep'"):
        enc(rewards)
    rewards = random_rewards(enc.variant)
    rewards["ego_area"] = rewards["ego_area"].flatten(-2)  # (B, n, 16)
    with pytest.raises(ValueError, match="'ego_area'"):
        enc(rewards)
    with pytest.raises(ValueError, match="drop_mask"):
        enc(random_rewards(enc.variant), torch.zeros(3, 5, 4, dtype=torch.bool))


def test_gradients_reach_every_embedder_and_null_token():
    enc = encoder()
    rewards = random_rewards(enc.variant)
    mask = torch.zeros(3, 5, len(enc.names), dtype=torch.bool)
    mask[0] = True  # one sample fully null, the rest fully kept
    enc(rewards, mask).square().sum().backward()
    for name, param in enc.named_parameters():
        assert param.grad is not None and param.grad.abs().sum() > 0, name
