"""A search space: config keys and the Optuna distribution each is drawn from, defined by run so that a
range may end at another parameter's value (s_min <= s_max without rejected trials).

sweeps/<name>.yaml, `space:`
  sampling.s_max: {type: float, low: 0.8, high: 1.0}
  sampling.s_min: {type: float, low: 0.5, high: "@sampling.s_max"}   # bounded by the value just drawn
  sampling.num_steps: {type: int, low: 2, high: 20, log: true}
  reward: {type: categorical, choices: [score_only, per_timestep]}
"""

from __future__ import annotations

from dataclasses import dataclass

import optuna

TYPES = ("float", "int", "categorical")


@dataclass(frozen=True)
class Parameter:
    key: str  # a Hydra override key, e.g. sampling.cfg_scale
    type: str
    low: float | str | None = None  # a number, or "@<key>" of a parameter listed earlier
    high: float | str | None = None
    log: bool = False
    step: float | None = None
    choices: tuple | None = None

    @classmethod
    def from_dict(cls, key: str, spec: dict) -> Parameter:
        if not isinstance(spec, dict) or spec.get("type") not in TYPES:
            raise ValueError(f"search space {key}: needs type in {TYPES}; got {spec!r}")
        allowed = {"type", "low", "high", "log", "step", "choices"}
        unknown = sorted(set(spec) - allowed)
        if unknown:
            raise ValueError(f"search space {key}: unknown keys {unknown}; allowed: {sorted(allowed)}")
        choices = tuple(spec["choices"]) if "choices" in spec else None
        parameter = cls(key, spec["type"], spec.get("low"), spec.get("high"), bool(spec.get("log", False)),
                        spec.get("step"), choices)  # fmt: skip
        parameter.check_static()
        return parameter

    def check_static(self) -> None:
        """Empty or malformed ranges are errors before any trial (bounds given as @keys: when drawn)."""
        if self.type == "categorical":
            if not self.choices:
                raise ValueError(f"search space {self.key}: categorical needs a non-empty choices list")
            return
        if self.low is None or self.high is None:
            raise ValueError(f"search space {self.key}: {self.type} needs low and high")
        if not isinstance(self.low, str) and not isinstance(self.high, str):
            _check_range(self.key, self.low, self.high, self.log)

    def suggest(self, trial: optuna.Trial, drawn: dict):
        if self.type == "categorical":
            return trial.suggest_categorical(self.key, list(self.choices))
        low, high = (_bound(self.key, b, drawn) for b in (self.low, self.high))
        _check_range(self.key, low, high, self.log)
        if self.type == "int":
            return trial.suggest_int(self.key, int(low), int(high), log=self.log, step=int(self.step or 1))
        return trial.suggest_float(self.key, float(low), float(high), log=self.log, step=self.step)


def _bound(key: str, bound, drawn: dict) -> float:
    if isinstance(bound, str):
        if not bound.startswith("@") or bound[1:] not in drawn:
            raise ValueError(
                f"search space {key}: bound {bound!r} must be '@<key>' of a parameter listed before it "
                f"(listed before: {sorted(drawn)})"
            )
        return drawn[bound[1:]]
    return bound


def _check_range(key: str, low, high, log: bool) -> None:
    if not low < high:
        raise ValueError(f"search space {key}: the range [{low}, {high}] is empty (need low < high)")
    if log and low <= 0:
        raise ValueError(f"search space {key}: a log range needs low > 0; got {low}")


class SearchSpace:
    def __init__(self, spec: dict):
        if not spec:
            raise ValueError("the search space is empty: give `space:` at least one parameter")
        self.parameters = [Parameter.from_dict(key, value) for key, value in spec.items()]
        for index, parameter in enumerate(self.parameters):
            earlier = {p.key: 0.0 for p in self.parameters[:index]}
            for bound in (parameter.low, parameter.high):
                if isinstance(bound, str):
                    _bound(parameter.key, bound, earlier)  # names an earlier parameter, or a clear error

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.parameters]

    def corners(self) -> list[dict]:
        """The settings whose configs must all be valid before a trial runs: every parameter at its low end,
        every one at its high end (a bound naming an earlier key takes that key's value in the same corner),
        and each categorical choice with the others at their low ends."""
        ends = [self._corner(lambda p, low, high: low), self._corner(lambda p, low, high: high)]
        for parameter in self.parameters:
            for choice in parameter.choices or ():
                ends.append({**ends[0], parameter.key: choice})
        return ends

    def _corner(self, pick) -> dict:
        drawn: dict = {}
        for p in self.parameters:
            if p.type == "categorical":
                drawn[p.key] = p.choices[0]
            else:
                drawn[p.key] = pick(p, _bound(p.key, p.low, drawn), _bound(p.key, p.high, drawn))
        return drawn

    def suggest(self, trial: optuna.Trial) -> dict:
        """{key: value} drawn in the listed order (a bound may name an earlier key)."""
        drawn: dict = {}
        for parameter in self.parameters:
            drawn[parameter.key] = parameter.suggest(trial, drawn)
        return drawn
