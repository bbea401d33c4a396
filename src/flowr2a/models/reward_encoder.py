"""The reward encoder: heterogeneous rewards r -> one condition vector r_c for the flow decoder (paper,
"Reward Encoder"; reference `RewardEncoderV7`).

    r_k^emb = n_k if r_k is dropped else Embed_k(r_k)        one embedder per reward, chosen by its kind
    r_c     = MLP(concat_k r_k^emb)

Which rewards exist is data, not code: a `RewardVariant` (conf/reward/*.yaml) lists `RewardSpec`s and the
encoder builds one embedder and one null token per spec. Guidance is data too: each spec declares the value
r_high asks of it (its `target`) and the variant lists the rewards r_high guides by default (`guided`).
The training loop owns the randomness: it draws `sample_drop_mask` (classifier-free-guidance dropout) and
calls `add_noise` (continuous-reward noise augmentation, training only) before `forward`; inference builds
masks with `null_mask_for`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from flowr2a.config_utils import from_dict
from flowr2a.models.embeddings import sinusoidal_embedding

KINDS = ("discrete", "continuous", "array")
SAMPLED = "sampled"  # a target drawn per proposal from U[sampling.s_min, s_max]: the paper's target score
MAX_PERIOD = 10_000.0  # longest sinusoid period, as for diffusion time embeddings
GRID_TOLERANCE = 1e-3  # how far a discrete value may sit from its class grid (float16 storage)


@dataclass(frozen=True)
class RewardSpec:
    name: str  # the batch metric name: `decoder/<name>` (e.g. "pdm_score", "ttc_time")
    kind: str  # "discrete" | "continuous" | "array"
    num_classes: int | None = None  # discrete only: value v in [0, 1] is class round(v * (num_classes - 1))
    shape: tuple[int, ...] = ()  # array only: the per-sample shape, e.g. (40,) or (8, 2)
    noise: bool = False  # continuous only: receives N(0, sigma^2) noise augmentation during training
    scale: float = 1.0  # continuous only: value * scale enters the sinusoid (1: reference, low frequencies)
    # r_high: what guidance asks of this reward (paper: its best value) — a number (every entry of an array)
    # or "sampled" (continuous only: the sampling control U[s_min, s_max]); null: it cannot be guided.
    target: float | str | None = None

    def __post_init__(self):
        where = f"reward spec {self.name!r}"
        if not isinstance(self.name, str) or not self.name or "." in self.name:
            raise ValueError(f"reward spec name={self.name!r} must be a non-empty string without '.'")
        if self.kind not in KINDS:
            raise ValueError(f"{where}: kind={self.kind!r}; allowed: {list(KINDS)}")
        if self.kind == "discrete":
            if not isinstance(self.num_classes, int) or self.num_classes < 2:
                raise ValueError(f"{where}: num_classes={self.num_classes!r} must be an integer >= 2")
        elif self.num_classes is not None:
            raise ValueError(f"{where}: num_classes={self.num_classes!r} is only allowed for kind 'discrete'")
        if self.kind == "array":
            if not self.shape or not all(isinstance(d, int) and d >= 1 for d in self.shape):
                raise ValueError(f"{where}: shape={list(self.shape)} must be a non-empty list of ints >= 1")
        elif self.shape != ():
            raise ValueError(f"{where}: shape={list(self.shape)} is only allowed for kind 'array'")
        if self.noise and self.kind != "continuous":
            # noise on a class label or a per-step array would change what the reward means
            raise ValueError(f"{where}: noise=true is only allowed for kind 'continuous', not {self.kind!r}")
        if not self.scale > 0:
            raise ValueError(f"{where}: scale={self.scale!r} must be > 0")
        self._check_target(where)

    def _check_target(self, where: str) -> None:
        target = self.target
        if isinstance(target, int) and not isinstance(target, bool):
            object.__setattr__(self, "target", float(target))  # `target: 1` is the same spec as 1.0
        if target is None or (target == SAMPLED and self.kind == "continuous"):
            return
        allowed = {
            "discrete": f"k / {(self.num_classes or 2) - 1} for k in 0..{(self.num_classes or 2) - 1}",
            "continuous": f"a number in [0, 1], {SAMPLED!r} or null",
            "array": "a finite number (every entry) or null",
        }[self.kind]
        number = isinstance(target, (int, float)) and not isinstance(target, bool) and math.isfinite(target)
        if number and self.kind == "discrete":
            number = not _off_grid(torch.tensor(float(target)), self).item()
        elif number and self.kind == "continuous":
            number = 0.0 <= target <= 1.0
        if not number:
            raise ValueError(f"{where}: target={target!r}; allowed: {allowed}")

    def to_index(self, value: Tensor) -> Tensor:
        """Discrete value (...) in {0, 1/(C-1), ..., 1} -> class index (...) int64."""
        return torch.round(value.float() * (self.num_classes - 1)).long()


@dataclass(frozen=True)
class RewardVariant:
    name: str
    specs: tuple[RewardSpec, ...]
    guided: tuple[str, ...] = ()  # the rewards r_high guides by default (`sampling.guided_rewards`)

    def __post_init__(self):
        if not self.specs:
            raise ValueError(f"reward variant {self.name!r} has no specs")
        names = [spec.name for spec in self.specs]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"reward variant {self.name!r} lists {duplicates} more than once")
        self.check_guided(self.guided, f"reward variant {self.name!r}: guided")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.specs)

    def spec(self, name: str) -> RewardSpec:
        return self.specs[self.names.index(name)]

    def check_guided(self, guided: Iterable[str], where: str = "sampling.guided_rewards") -> None:
        """Refuse guiding a reward the variant lacks, or one without a target (r_high would not know what
        to ask of it)."""
        guided = list(guided)
        unknown = [name for name in guided if name not in self.names]
        if unknown:
            raise ValueError(f"{where}={guided} names {unknown}, not in reward variant {self.name!r} "
                             f"{list(self.names)}")  # fmt: skip
        untargeted = [name for name in guided if self.spec(name).target is None]
        if untargeted:
            raise ValueError(
                f"{where}={guided} guides {untargeted}, which declare no target in reward variant "
                f"{self.name!r}; guidable: {[s.name for s in self.specs if s.target is not None]}"
            )

    @classmethod
    def from_dict(cls, data: Mapping, path: str = "reward") -> RewardVariant:
        """Strict build from a plain mapping (or a Hydra node): `{name: str, specs: [RewardSpec fields]}`."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{path} must be a mapping with keys ['name', 'specs']; got {data!r}")
        unknown = sorted(set(data) - {"name", "specs", "guided"})
        missing = sorted({"name", "specs"} - set(data))
        if unknown or missing:
            raise ValueError(
                f"{path}: unknown keys {unknown}, missing keys {missing}; allowed: ['name', 'specs', 'guided']"
            )
        if isinstance(data["specs"], (str, Mapping)) or not isinstance(data["specs"], Iterable):
            raise ValueError(f"{path}.specs must be a list of reward specs; got {data['specs']!r}")
        specs = tuple(
            from_dict(RewardSpec, _plain(spec), f"{path}.specs[{i}]") for i, spec in enumerate(data["specs"])
        )
        guided = data.get("guided", ())
        if isinstance(guided, (str, Mapping)) or not isinstance(guided, Iterable):
            raise ValueError(f"{path}.guided must be a list of reward names; got {guided!r}")
        return cls(name=data["name"], specs=specs, guided=tuple(guided))


@dataclass(frozen=True)
class RewardEncoderConfig:
    embed_dim: int = 256  # E: one embedding per reward
    cond_dim: int = 256  # the condition vector r_c fed to the decoder's AdaLN
    continuous_hidden: int = 1024  # sinusoid(E) -> hidden -> E
    array_hidden: int = 512  # flattened array -> hidden -> E
    fusion_hidden: int | None = None  # concat(R * E) -> hidden -> cond_dim; None: R * E as the reference
    null_init_std: float = 0.02  # null tokens n_k ~ N(0, std^2)
    # Classifier-free-guidance dropout, one mode per sample: keep every reward, drop every reward
    # (the unconditional branch), or drop each reward independently with drop_each_p (arbitrary subsets).
    keep_all: float = 0.5
    drop_all: float = 0.1
    drop_each: float = 0.4
    drop_each_p: float = 0.5

    def __post_init__(self):
        for key in ("embed_dim", "cond_dim", "continuous_hidden", "array_hidden"):
            if getattr(self, key) < 1:
                raise ValueError(f"reward_encoder.{key}={getattr(self, key)} must be >= 1")
        if self.fusion_hidden is not None and self.fusion_hidden < 1:
            raise ValueError(f"reward_encoder.fusion_hidden={self.fusion_hidden} must be >= 1 or null")
        if self.embed_dim % 2:
            raise ValueError(f"reward_encoder.embed_dim={self.embed_dim} must be even (cos and sin halves)")
        if self.null_init_std < 0:
            raise ValueError(f"reward_encoder.null_init_std={self.null_init_std} must be >= 0")
        for key in ("keep_all", "drop_all", "drop_each", "drop_each_p"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"reward_encoder.{key}={getattr(self, key)} must lie in [0, 1]")
        total = self.keep_all + self.drop_all + self.drop_each
        if abs(total - 1.0) > 1e-6:
            raise ValueError(
                f"reward_encoder.keep_all + drop_all + drop_each = {self.keep_all} + {self.drop_all} + "
                f"{self.drop_each} = {total}; they are the probabilities of the three modes and must sum to 1"
            )


class DiscreteEmbedder(nn.Module):
    def __init__(self, spec: RewardSpec, cfg: RewardEncoderConfig):
        super().__init__()
        self.spec = spec
        self.table = nn.Embedding(spec.num_classes, cfg.embed_dim)

    def forward(self, value: Tensor) -> Tensor:  # (...) -> (..., E)
        return self.table(self.spec.to_index(value))


class ContinuousEmbedder(nn.Module):
    def __init__(self, spec: RewardSpec, cfg: RewardEncoderConfig):
        super().__init__()
        self.spec = spec
        self.embed_dim = cfg.embed_dim
        self.mlp = nn.Sequential(
            nn.Linear(cfg.embed_dim, cfg.continuous_hidden),
            nn.Mish(),
            nn.Linear(cfg.continuous_hidden, cfg.embed_dim),
        )

    def forward(self, value: Tensor) -> Tensor:  # (...) -> (..., E)
        # Cosines first: the order the rewards were always embedded in (trained checkpoints need it).
        features = sinusoidal_embedding(
            value * self.spec.scale, self.embed_dim, max_period=MAX_PERIOD, cos_first=True
        )
        return self.mlp(features)


class ArrayEmbedder(nn.Module):
    def __init__(self, spec: RewardSpec, cfg: RewardEncoderConfig):
        super().__init__()
        self.spec = spec
        self.mlp = nn.Sequential(
            nn.Linear(math.prod(spec.shape), cfg.array_hidden),
            nn.ReLU(),
            nn.Linear(cfg.array_hidden, cfg.embed_dim),
        )

    def forward(self, value: Tensor) -> Tensor:  # (..., *shape) -> (..., E)
        flat = value.float().flatten(start_dim=value.dim() - len(self.spec.shape))  # (..., prod(shape))
        return self.mlp(flat)


EMBEDDERS = {"discrete": DiscreteEmbedder, "continuous": ContinuousEmbedder, "array": ArrayEmbedder}


class RewardEncoder(nn.Module):
    def __init__(self, variant: RewardVariant, cfg: RewardEncoderConfig):
        super().__init__()
        self.variant = variant
        self.cfg = cfg
        num = len(variant.specs)  # R
        self.embedders = nn.ModuleDict({s.name: EMBEDDERS[s.kind](s, cfg) for s in variant.specs})
        self.null = nn.Parameter(torch.randn(num, cfg.embed_dim) * cfg.null_init_std)  # (R, E): n_k
        hidden = cfg.fusion_hidden or num * cfg.embed_dim
        self.fusion = nn.Sequential(
            nn.Linear(num * cfg.embed_dim, hidden),
            nn.SiLU(),
            nn.Linear(hidden, cfg.cond_dim),
            nn.LayerNorm(cfg.cond_dim),
        )

    @property
    def names(self) -> tuple[str, ...]:
        return self.variant.names

    def embed(self, rewards: Mapping[str, Tensor]) -> Tensor:
        """Per-reward embeddings before dropout and fusion: (..., R, E), in spec order."""
        self._check(rewards)
        return torch.stack([self.embedders[name](rewards[name]) for name in self.names], dim=-2)

    def forward(self, rewards: Mapping[str, Tensor], drop_mask: Tensor | None = None) -> Tensor:
        """rewards: name -> (...) or (..., *shape); drop_mask (..., R) bool, True = use the null token.
        Returns r_c (..., cond_dim)."""
        emb = self.embed(rewards)  # (..., R, E)
        if drop_mask is not None:
            self._check_mask(drop_mask, emb.shape[:-2])
            emb = torch.where(drop_mask[..., None], self.null.to(emb.dtype), emb)  # (..., R, E)
        return self.fusion(emb.flatten(start_dim=-2))  # (..., cond_dim)

    def sample_drop_mask(
        self,
        shape: tuple[int, ...] | torch.Size,
        generator: torch.Generator | None = None,
        device: torch.device | str | None = None,
    ) -> Tensor:
        """The three-mode CFG dropout, one mode per sample: (*shape, R) bool, True = dropped."""
        cfg = self.cfg
        device = self.null.device if device is None else device
        shape = tuple(shape)
        mode = torch.rand(shape, generator=generator, device=device)[..., None]  # (*shape, 1)
        each = torch.rand((*shape, len(self.names)), generator=generator, device=device) < cfg.drop_each_p
        drop_all = (mode >= cfg.keep_all) & (mode < cfg.keep_all + cfg.drop_all)
        partial = mode >= cfg.keep_all + cfg.drop_all
        return drop_all | (partial & each)  # (*shape, R)

    def add_noise(
        self, rewards: Mapping[str, Tensor], sigma: float, generator: torch.Generator | None = None
    ) -> dict[str, Tensor]:
        """A new dict where every noise=True reward gets N(0, sigma^2) noise, clipped to [0, 1]; other
        entries are passed through. Training only: it turns exact scores into bands of plausible scores."""
        if not sigma >= 0:
            raise ValueError(f"reward noise sigma={sigma!r} must be >= 0")
        self._check_present(rewards)
        out = dict(rewards)
        if sigma == 0:
            return out
        for spec in self.variant.specs:
            if spec.noise:
                value = rewards[spec.name]
                noise = torch.randn(value.shape, generator=generator, device=value.device, dtype=value.dtype)
                out[spec.name] = (value + sigma * noise).clamp(0.0, 1.0)
        return out

    def null_mask_for(self, names_to_keep: Iterable[str], batch_shape: tuple[int, ...] = ()) -> Tensor:
        """(*batch_shape, R) bool mask that nulls every reward not in `names_to_keep` (empty: all null,
        the unconditional branch)."""
        keep = set(names_to_keep)
        unknown = sorted(keep - set(self.names))
        if unknown:
            raise ValueError(
                f"cannot keep {unknown}: not in reward variant {self.variant.name!r} {list(self.names)}"
            )
        mask = torch.tensor([name not in keep for name in self.names], device=self.null.device)  # (R,)
        return mask.expand(*batch_shape, len(self.names))

    def _check_present(self, rewards: Mapping[str, Tensor]) -> None:
        missing = [name for name in self.names if name not in rewards]
        if missing:
            raise KeyError(
                f"rewards {missing} are missing; reward variant {self.variant.name!r} needs {list(self.names)}"
            )

    def _check(self, rewards: Mapping[str, Tensor]) -> None:
        self._check_present(rewards)
        batch_shapes = {}
        for spec in self.variant.specs:
            value = rewards[spec.name]
            split = value.dim() - len(spec.shape)
            if split < 0 or tuple(value.shape[split:]) != spec.shape:
                raise ValueError(
                    f"reward {spec.name!r} has shape {list(value.shape)}; expected (..., *{list(spec.shape)})"
                )
            batch_shapes[spec.name] = tuple(value.shape[:split])
        if len(set(batch_shapes.values())) > 1:
            raise ValueError(f"rewards disagree on their batch shape: {batch_shapes}")
        self._check_discrete(rewards)

    def _check_discrete(self, rewards: Mapping[str, Tensor]) -> None:
        # An off-grid value would silently land in a neighbouring class (or index out of the table).
        specs = [s for s in self.variant.specs if s.kind == "discrete"]
        if not specs:
            return
        bad = [_off_grid(rewards[s.name], s).any() for s in specs]
        if torch.stack(bad).any():  # one host sync for all discrete rewards
            spec = next(s for s, b in zip(specs, bad) if b)
            values = torch.unique(rewards[spec.name].float()).tolist()[:10]
            raise ValueError(
                f"reward {spec.name!r} holds values {values}; allowed: k / {spec.num_classes - 1} "
                f"for k in 0..{spec.num_classes - 1}"
            )

    def _check_mask(self, drop_mask: Tensor, batch_shape: torch.Size) -> None:
        if drop_mask.dtype != torch.bool or drop_mask.shape[-1:] != (len(self.names),):
            raise ValueError(
                f"drop_mask must be bool (..., R={len(self.names)}); got {drop_mask.dtype} {list(drop_mask.shape)}"
            )
        try:
            fits = torch.broadcast_shapes(drop_mask.shape[:-1], batch_shape) == batch_shape
        except RuntimeError:
            fits = False
        if not fits:
            raise ValueError(
                f"drop_mask batch shape {list(drop_mask.shape[:-1])} does not broadcast to {list(batch_shape)}"
            )


def _off_grid(value: Tensor, spec: RewardSpec) -> Tensor:
    scaled = value.float() * (spec.num_classes - 1)
    index = torch.round(scaled)
    return ((scaled - index).abs() > GRID_TOLERANCE) | (index < 0) | (index > spec.num_classes - 1)


def _plain(spec) -> dict:
    """A Hydra/OmegaConf node or mapping -> a dict with lists for sequences (from_dict makes tuples)."""
    if not isinstance(spec, Mapping):
        raise ValueError(f"a reward spec must be a mapping of RewardSpec fields; got {spec!r}")
    return {key: list(value) if _is_sequence(value) else value for key, value in spec.items()}


def _is_sequence(value) -> bool:
    return isinstance(value, Iterable) and not isinstance(value, (str, bytes, Mapping))
