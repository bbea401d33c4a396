"""Hydra-MDP, the scoring-based planner (docs/method.md §6.2, GTRS-Dense's `hydra_model.py`; paper Table 1).

Every entry of the fixed trajectory vocabulary (V x 8 x 3, the dataset's) is a candidate:

  1. Each entry's 8 x 3 poses, flattened, go through an MLP: one query per entry, shared by all scenes.
  2. The ego status (the scene's status token) is added to every query.
  3. A transformer decoder over the scene's context tokens (cross-attention + FFN per layer).
  4. One head per sub-score (logits, BCE against the simulated labels of every entry) and the imitation
     head (logits over the vocabulary, cross-entropy against softmax(-d^2 / temperature), d^2 the summed
     squared difference of an entry's 8 x 3 poses to the human trajectory).
  5. Inference: the weighted log-score aggregation, argmax over the vocabulary (`aggregate_scores`).

Not copied: GTRS's self-attention across the vocabulary embeddings (quadratic in V; our queries are
independent candidates, so the scorer's cost stays linear in V), and its 40-step poses (the dataset's
vocabulary view is 8 poses at 0.5 s, what the other planners output).

Aggregation (NAVSIM's structure): the multiplicative sub-scores (GATES) enter as w_k log sigma(s_k), the
weighted-average ones (AVERAGED) as w_average log(sum_k w_k sigma(s_k)), the imitation as
w_imi log softmax(imi). The default weights are the NAVSIM-v1 form of the Hydra family,
0.05 imi + 0.5 NC + 0.5 DAC + 8 log(5 TTC + 2 C + 5 EP); they are inference-time knobs, so tune them on
the validation split without training again:
    python evaluate.py checkpoint=<run>/checkpoints/last.ckpt model=hydra_mdp evaluation.split=val \\
        model.inference_weights.ep_v1=3.0 model.inference_weights.average=6.0
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowr2a.config_utils import from_dict
from flowr2a.data.features import FeatureConfig
from flowr2a.data.label_schema import TERNARY
from flowr2a.models.perception import POSE_DIMS, PerceptionConfig, PerceptionEncoder, SceneFeatures
from flowr2a.models.planner import BaselinePlanner
from flowr2a.models.sampling_config import SamplingConfig

GATES = ("nc", "nc_v1", "dac", "ddc", "ddc_v1", "tlc")  # multiplicative in PDMS / EPDMS
AVERAGED = ("ep", "ep_v1", "ttc", "ttc_v1", "c", "lk", "hc")  # weighted average in PDMS / EPDMS
IMITATION, AVERAGE = "imi", "average"  # the inference weights that are not a sub-score head


@dataclass(frozen=True)
class HydraMDPConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    num_vocab: int = 1024  # V, the dataset's vocabulary (conf: vocab.size)
    num_poses: int = 8
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    ffn_dim: int = 256
    dropout: float = 0.0
    head_hidden: int = 256  # hidden width of each head's MLP
    # sub-score heads, each with its BCE loss weight; the names are the dataset's label metrics
    score_heads: dict[str, float] = field(
        default_factory=lambda: {"nc_v1": 3.0, "dac": 3.0, "ttc_v1": 4.0, "ep_v1": 2.0, "c": 1.0}
    )
    imitation_weight: float = 1.0
    imitation_temperature: float = 0.5  # sigma of softmax(-d^2 / sigma)
    train_vocab_fraction: float = 1.0  # share of the vocabulary scored per training step (GTRS-Dense: 0.5)
    inference_weights: dict[str, float] = field(
        default_factory=lambda: {
            "imi": 0.05, "nc_v1": 0.5, "dac": 0.5, "average": 8.0, "ttc_v1": 5.0, "c": 2.0, "ep_v1": 5.0,
        }
    )  # fmt: skip

    def __post_init__(self):
        unknown = sorted(set(self.score_heads) - set(GATES + AVERAGED))
        if unknown or not self.score_heads:
            raise ValueError(
                f"model.score_heads={sorted(self.score_heads)}: unknown {unknown}; allowed: {GATES + AVERAGED}"
            )
        check_inference_weights(self.inference_weights, tuple(self.score_heads))
        if self.d_model % self.num_heads:
            raise ValueError(f"model.d_model={self.d_model} must be divisible by num_heads={self.num_heads}")
        if self.imitation_temperature <= 0 or not 0 < self.train_vocab_fraction <= 1:
            raise ValueError(
                f"model.imitation_temperature={self.imitation_temperature} must be > 0 and "
                f"model.train_vocab_fraction={self.train_vocab_fraction} in (0, 1]"
            )

    @classmethod
    def from_dict(cls, data: dict | None, features: FeatureConfig, num_vocab: int) -> HydraMDPConfig:
        data = dict(data or {})
        perception = PerceptionConfig.from_model_config(
            data.pop("perception", None), features, "model.perception"
        )
        cfg = from_dict(cls, data, "model")
        return dataclasses.replace(
            cfg, perception=perception, num_vocab=num_vocab, num_poses=perception.num_poses
        )


def check_inference_weights(weights: dict[str, float], heads: tuple[str, ...]) -> None:
    allowed = (IMITATION, AVERAGE, *heads)
    unknown = sorted(set(weights) - set(allowed))
    if unknown:
        raise ValueError(
            f"model.inference_weights has {unknown}; allowed (the trained heads): {list(allowed)}"
        )
    if any(w < 0 for w in weights.values()):
        raise ValueError(f"model.inference_weights={weights}: weights must be >= 0")
    averaged = [k for k in weights if k in AVERAGED and weights[k] > 0]
    if weights.get(AVERAGE, 0.0) > 0 and not averaged:
        raise ValueError(
            f"model.inference_weights.average={weights[AVERAGE]} needs a positive weight on one of {AVERAGED}"
        )


def aggregate_scores(logits: dict[str, Tensor], weights: dict[str, float]) -> Tensor:
    """The log-space aggregation (module docstring): head logits (B, V) each -> scores (B, V)."""
    score = torch.zeros_like(next(iter(logits.values())))  # (B, V)
    if weights.get(IMITATION, 0.0):
        score = score + weights[IMITATION] * logits[IMITATION].log_softmax(dim=-1)
    for name in GATES:
        if weights.get(name, 0.0):
            score = score + weights[name] * F.logsigmoid(logits[name])
    if weights.get(AVERAGE, 0.0):
        average = sum(w * logits[k].sigmoid() for k, w in weights.items() if k in AVERAGED)  # (B, V)
        score = score + weights[AVERAGE] * average.clamp(min=1e-12).log()
    return score


def imitation_target(vocabulary: Tensor, human: Tensor, temperature: float) -> Tensor:
    """softmax(-d^2 / temperature) over the vocabulary: (V, 8, 3), (B, 8, 3) -> (B, V).

    d^2 sums the squared differences over the 8 poses and (x, y, heading), as GTRS does."""
    d2 = (vocabulary[None] - human[:, None]).square().flatten(2).sum(-1)  # (B, V)
    return (-d2 / temperature).softmax(dim=-1)


def _mlp(d_in: int, d_hidden: int, d_out: int, hidden_layers: int = 1) -> nn.Sequential:
    layers, width = [], d_in
    for _ in range(hidden_layers):
        layers += [nn.Linear(width, d_hidden), nn.ReLU(inplace=True)]
        width = d_hidden
    return nn.Sequential(*layers, nn.Linear(width, d_out))


class ScorerLayer(nn.Module):
    """Post-norm cross-attention to the scene, then an FFN (nn.TransformerDecoderLayer without self-attention)."""

    def __init__(self, cfg: HydraMDPConfig):
        super().__init__()
        d = cfg.d_model
        self.attention = nn.MultiheadAttention(d, cfg.num_heads, dropout=cfg.dropout, batch_first=True)
        self.ffn = nn.Sequential(
            nn.Linear(d, cfg.ffn_dim),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.ffn_dim, d),
        )
        self.norm_attention, self.norm_ffn = nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, q: Tensor, memory: Tensor) -> Tensor:
        # q (B, V, D); memory (B, T, D)
        q = self.norm_attention(q + self.drop(self.attention(q, memory, memory, need_weights=False)[0]))
        return self.norm_ffn(q + self.drop(self.ffn(q)))


class HydraMDP(BaselinePlanner):
    PLAN_STEP = "scorer"  # all V entries scored, aggregated, top N

    def __init__(self, cfg: HydraMDPConfig):
        super().__init__()
        self.cfg = cfg
        self.perception = PerceptionEncoder(cfg.perception)
        # The dataset's vocabulary, copied in before training (`set_vocabulary`); persistent, so it travels
        # inside the checkpoint and evaluation needs no data module to rebuild it.
        self.register_buffer("vocabulary", torch.zeros(cfg.num_vocab, cfg.num_poses, POSE_DIMS))
        self.register_buffer("vocabulary_set", torch.tensor(False))
        d, d_ctx = cfg.d_model, cfg.perception.d_model
        self.embed = _mlp(cfg.num_poses * POSE_DIMS, cfg.ffn_dim, d)
        self.memory_proj = nn.Linear(d_ctx, d) if d_ctx != d else nn.Identity()
        self.layers = nn.ModuleList(ScorerLayer(cfg) for _ in range(cfg.num_layers))
        self.heads = nn.ModuleDict({name: _mlp(d, cfg.head_hidden, 1) for name in cfg.score_heads})
        self.imitation_head = _mlp(d, cfg.head_hidden, 1, hidden_layers=2)  # GTRS: 256 -> 1024 -> 1024 -> 1

    @classmethod
    def from_config(cls, model: dict, features: FeatureConfig, vocab: dict) -> HydraMDP:
        return cls(HydraMDPConfig.from_dict(model, features, int(vocab["size"])))

    def take_data(self, data, fit: bool) -> None:
        if fit:  # a resumed fit gets the checkpoint's (equal) vocabulary right after this
            self.set_vocabulary(torch.from_numpy(data.vocabulary_poses()).to(self.vocabulary.device))
        data.serve_vocab_labels(tuple(self.cfg.score_heads))  # the losses read every entry's labels

    def apply_inference_knobs(self, model: dict) -> None:
        weights = model.get("inference_weights")
        if weights is not None:
            check_inference_weights(weights, tuple(self.cfg.score_heads))
            self.set_inference_weights(weights)

    def planner_losses(self, features, batch, split, online) -> dict[str, Tensor]:
        """Per-head BCE against the labels of the whole vocabulary (`vocab/<metric>`), weighted by
        `score_heads`, plus the imitation cross-entropy."""
        cfg = self.cfg
        entries = None  # the whole vocabulary, or GTRS-Dense's random share of it per step
        if self.training and cfg.train_vocab_fraction < 1:
            count = max(1, round(cfg.train_vocab_fraction * cfg.num_vocab))
            entries = torch.randperm(cfg.num_vocab, device=self.vocabulary.device)[:count]  # (V',)
        logits = self.score_vocabulary(features, entries)  # (B, V') each
        out = {}
        for name in cfg.score_heads:
            label = batch[f"vocab/{name}"].float()  # (B, V)
            label = label if entries is None else label[:, entries]
            target = (label == 1.0).float() if name in TERNARY else label  # 0.5 -> 0 (GTRS)
            out[name] = F.binary_cross_entropy_with_logits(logits[name], target)
        poses = self.vocabulary if entries is None else self.vocabulary[entries]
        human = batch["target/human_poses"].float()  # (B, 8, 3)
        target = imitation_target(poses, human, cfg.imitation_temperature)  # (B, V')
        out[IMITATION] = -(target * logits[IMITATION].log_softmax(dim=-1)).sum(-1).mean()
        out["total"] = cfg.imitation_weight * out[IMITATION] + sum(
            w * out[k] for k, w in cfg.score_heads.items()
        )
        return out

    def set_vocabulary(self, poses: Tensor) -> None:
        if tuple(poses.shape) != tuple(self.vocabulary.shape):
            raise ValueError(
                f"vocabulary of shape {tuple(poses.shape)}; this model was built for {tuple(self.vocabulary.shape)}"
            )
        self.vocabulary.copy_(poses)
        self.vocabulary_set.fill_(True)

    def set_inference_weights(self, weights: dict[str, float]) -> None:
        """Other aggregation weights for a trained model (an inference-time knob: the heads stay)."""
        self.cfg = dataclasses.replace(self.cfg, inference_weights={k: float(v) for k, v in weights.items()})

    def score_vocabulary(self, features: SceneFeatures, entries: Tensor | None = None) -> dict[str, Tensor]:
        """Logits (B, V') of every head (and `imi`) for vocabulary entries `entries` (V',), default all."""
        if not bool(self.vocabulary_set):
            raise RuntimeError("HydraMDP's vocabulary was never set (set_vocabulary before training)")
        poses = self.vocabulary if entries is None else self.vocabulary[entries]  # (V', 8, 3)
        memory = self.memory_proj(features.context)  # (B, T, D)
        # 1-2. one query per entry, plus the scene's status token (the last context token)
        q = self.embed(poses.flatten(1))[None] + memory[:, -1:]  # (B, V', D)
        # 3. the decoder over the scene tokens
        for layer in self.layers:
            q = layer(q, memory)
        # 4. heads
        logits = {name: head(q).squeeze(-1) for name, head in self.heads.items()}  # (B, V') each
        logits[IMITATION] = self.imitation_head(q).squeeze(-1)
        return logits

    @torch.no_grad()
    def propose(
        self, features: SceneFeatures, sampling: SamplingConfig, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """The top N = min(sampling.num_proposals, V) entries by aggregated score, best first: proposals
        (B, N, 8, 3) and their scores (B, N). The rest of `sampling` does not apply."""
        scores = aggregate_scores(self.score_vocabulary(features), self.cfg.inference_weights)  # (B, V)
        top, index = scores.topk(min(sampling.num_proposals, self.cfg.num_vocab), dim=-1)  # (B, N) each
        return self.vocabulary[index], top  # (B, N, 8, 3), (B, N)
