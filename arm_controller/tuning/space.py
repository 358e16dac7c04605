"""What ``arm-tune`` searches: the parameters a law declares tunable, in its config's field metadata.

A field declared with ``param(..., tune=Tune(low, high, symbol=..., default=...))``
(:class:`arm_sim.params.Tune`) is a dimension of the search: a number in [low, high]
(log scale unless ``log=False``), one optuna parameter per joint when the field is an
array, or one of the field's ``choices``. Fields with ``default=True`` are searched
unless told otherwise; the others only when asked for (``--tune NAME,...``). Any
installed law can be tuned this way; the paper's laws declare theirs exactly as a plugin
does (:mod:`arm_controller.controllers.config`): the switching gains (delta with eta,
rho, varphi) searched by default, varpi, the NN width and learning rate and the
velocity's start on request. Only the sum k of a sliding-mode law's switching gains
enters the law, so many splits of one k are equivalent; the tuner reports the split it
found and the sum.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

from arm_controller.controllers import registry
from arm_sim import params
from arm_sim.params import ConfigError

__all__ = [
    "Dimension",
    "check_controller",
    "dimensions_of",
    "overrides_from",
    "parse_ranges",
    "space_for",
    "suggest",
]


class TrialLike(Protocol):
    """The part of an optuna trial a dimension asks for its value."""

    def suggest_float(self, name: str, low: float, high: float, *, log: bool = False) -> float:
        """A float in [low, high]."""

    def suggest_categorical(self, name: str, choices: Sequence[str]) -> Any:
        """One of ``choices``."""


@dataclass(frozen=True)
class Dimension:
    """One tuned field of the controller config: per joint (one optuna parameter each) or one value."""

    symbol: str  # the name of the optuna parameter and of --range (the paper's, where it has one)
    field: str  # the config field it sets
    low: float = 0.0
    high: float = 0.0
    joints: int = 0  # per joint: the field's length; 0: one value
    choices: tuple[str, ...] = ()  # a categorical dimension (no range)
    meaning: str = ""
    log: bool = True
    default: bool = True  # searched unless told otherwise (else only with --tune)
    joint_ranges: tuple[tuple[int, float, float], ...] = ()  # (joint from 1, low, high): --range SYMBOL_J=...

    @property
    def per_joint(self) -> bool:
        """Whether the field holds one value per joint."""
        return self.joints > 0

    @property
    def names(self) -> tuple[str, ...]:
        """The optuna parameter names: ``rho_1``, ``rho_2``, or ``nn_width``."""
        return tuple(f"{self.symbol}_{j + 1}" for j in range(self.joints)) if self.per_joint else (self.symbol,)

    def describe(self) -> str:
        """``rho (tde_error_bound) per joint in [0.001, 100], log`` (for --help and the docs)."""
        if self.choices:
            return f"{self.symbol} in {{{', '.join(self.choices)}}}"
        joint = " per joint" if self.per_joint else ""
        scale = ", log" if self.log else ""
        own = "".join(f", {self.symbol}_{j} in [{lo:g}, {hi:g}]" for j, lo, hi in self.joint_ranges)
        return f"{self.symbol} ({self.field}){joint} in [{self.low:g}, {self.high:g}]{own}{scale}"

    def range_of(self, joint: int) -> tuple[float, float]:
        """The search range of joint ``joint`` (from 1): its own (--range SYMBOL_J=...), else the symbol's."""
        own = [(lo, hi) for j, lo, hi in self.joint_ranges if j == joint]
        return own[-1] if own else (self.low, self.high)

    def suggest(self, trial: TrialLike) -> Any:
        """The config value for this dimension, asked of ``trial``."""
        if self.choices:
            return trial.suggest_categorical(self.symbol, list(self.choices))
        values = [trial.suggest_float(n, *self.range_of(j + 1), log=self.log) for j, n in enumerate(self.names)]
        return tuple(values) if self.per_joint else values[0]

    def value_of(self, params: Mapping[str, Any]) -> Any:
        """The config value for this dimension from a finished trial's ``params``."""
        if self.choices:
            return params[self.symbol]
        values = [float(params[n]) for n in self.names]
        return tuple(values) if self.per_joint else values[0]


def dimensions_of(config_class: type) -> tuple[Dimension, ...]:
    """Every tunable field of a law's config class, in field order."""
    dims = []
    for p in params.schema(config_class):
        tune = p.spec.tune
        if tune is None:
            continue
        joints = len(p.default) if p.is_array and isinstance(p.default, tuple) else 0
        dims.append(Dimension(tune.symbol or p.name, p.name, tune.low, tune.high, joints, p.spec.choices,
                              p.spec.description, tune.log, tune.default))
    return tuple(dims)


def check_controller(name: str, option: str = "--controller") -> str:
    """``name`` when it is an installed law with a tunable field (else ConfigError naming the option)."""
    cls = registry.get(name, option).config_class
    if not dimensions_of(cls):
        raise ConfigError(option, f"got {name!r}, whose config declares no tunable parameter "
                                  "(declare one with param(..., tune=Tune(low, high)); see docs/plugins.md)")
    return name


def parse_ranges(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``--range SYMBOL=LOW:HIGH`` items as {symbol: (low, high)}, 0 < LOW < HIGH (log scale)."""
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        symbol, sep, text = item.partition("=")
        low_text, colon, high_text = text.partition(":")
        if not symbol or not sep or not colon:
            raise ConfigError("--range", f"got {item!r}; expected SYMBOL=LOW:HIGH")
        try:
            low, high = float(low_text), float(high_text)
        except ValueError:
            raise ConfigError("--range", f"got {item!r}; LOW and HIGH must be numbers") from None
        if not (0.0 < low < high and math.isfinite(high)):
            raise ConfigError("--range", f"got {item!r}; expected 0 < LOW < HIGH < inf (a log scale)")
        out[symbol] = (low, high)
    return out


def space_for(controller: str, extras: Sequence[str] = (), ranges: Mapping[str, tuple[float, float]] | None = None,
              joints: int | None = None) -> tuple[Dimension, ...]:
    """The dimensions tuned for ``controller``: its default ones, then the ``extras`` asked for;
    a per-joint one with ``joints`` values (the arm's; None: the config's default length).

    An extra or a --range the law does not have is refused (ConfigError naming the option)."""
    every = dimensions_of(registry.config_class(check_controller(controller)))
    if joints is not None:
        every = tuple(replace(d, joints=joints) if d.per_joint else d for d in every)
    dims = [d for d in every if d.default]
    available = {d.symbol: d for d in every if not d.default}
    for name in extras:
        if name in (d.symbol for d in dims):
            raise ConfigError("--tune", f"got {name!r} twice, or a parameter tuned anyway; name each extra once")
        if name not in available:
            raise ConfigError("--tune", f"got {name!r} (not an extra of {controller}); expected a comma list of "
                                        f"{', '.join(available) or 'nothing: it has no extras'}")
        dims.append(available[name])
    for symbol, (low, high) in (ranges or {}).items():
        stem, _, joint = symbol.rpartition("_")
        at = [i for i, d in enumerate(dims) if d.symbol == stem and d.per_joint and joint.isdigit()]
        if at and symbol not in (d.symbol for d in dims):  # SYMBOL_J: one joint's range
            d = dims[at[0]]
            if not 1 <= int(joint) <= d.joints:
                raise ConfigError("--range", f"{symbol}: {stem} has joints 1 to {d.joints}")
            dims[at[0]] = replace(d, joint_ranges=(*d.joint_ranges, (int(joint), low, high)))
            continue
        at = [i for i, d in enumerate(dims) if d.symbol == symbol]
        if not at or dims[at[0]].choices:
            raise ConfigError("--range", f"{symbol} is not tuned for {controller}; tuned: "
                                         f"{', '.join(d.symbol for d in dims if not d.choices)} (SYMBOL_J: joint J's "
                                         "range of a per-joint one)")
        dims[at[0]] = replace(dims[at[0]], low=low, high=high)
    return tuple(dims)


def suggest(trial: TrialLike, dims: Sequence[Dimension]) -> dict[str, Any]:
    """Controller overrides {field: value} of one trial."""
    return {d.field: d.suggest(trial) for d in dims}


def overrides_from(params: Mapping[str, Any], dims: Sequence[Dimension]) -> dict[str, Any]:
    """Controller overrides {field: value} of a finished trial's ``params``."""
    return {d.field: d.value_of(params) for d in dims}
