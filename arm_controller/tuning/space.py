"""What ``arm-tune`` searches: the switching gains the paper leaves open, and optional extras.

A sliding-mode law's switching gain per joint is ``k = delta + eta`` (NFTSMC),
``delta + rho`` (NFTSMC+TDE) or ``delta + varphi + rho`` (proposed); the tuner searches
each named gain per joint on a log scale (:data:`GAINS`), and on request (``--tune``)
the extras of :data:`EXTRAS`: varpi, the NN width and learning rate (proposed law only),
and the reported velocity's start (``initial_velocity``, every law). Only the sum k
enters the law, so many splits of one k are equivalent; the tuner reports the split it
found and the sum.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

from arm_controller.controllers import registry
from arm_controller.controllers.config import (
    ControllerConfig,
    NFTSMCConfig,
    NFTSMCTDEConfig,
    ProposedConfig,
    SlidingModeConfig,
)
from arm_sim.params import ConfigError

__all__ = [
    "EXTRAS",
    "GAINS",
    "Dimension",
    "check_controller",
    "overrides_from",
    "parse_ranges",
    "sliding_mode_types",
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
    """One tuned field of the controller config: per joint (two optuna parameters) or one value."""

    symbol: str  # the paper's name, used for the optuna parameter and --range
    field: str  # the config field it sets
    low: float = 0.0
    high: float = 0.0
    per_joint: bool = True
    choices: tuple[str, ...] = ()  # a categorical dimension (no range)
    meaning: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        """The optuna parameter names: ``rho_1``, ``rho_2``, or ``nn_width``."""
        return (f"{self.symbol}_1", f"{self.symbol}_2") if self.per_joint else (self.symbol,)

    def describe(self) -> str:
        """``rho (tde_error_bound) per joint in [0.001, 100], log`` (for --help and the docs)."""
        if self.choices:
            return f"{self.symbol} in {{{', '.join(self.choices)}}}"
        joint = " per joint" if self.per_joint else ""
        return f"{self.symbol} ({self.field}){joint} in [{self.low:g}, {self.high:g}], log"

    def suggest(self, trial: TrialLike) -> Any:
        """The config value for this dimension, asked of ``trial``."""
        if self.choices:
            return trial.suggest_categorical(self.symbol, list(self.choices))
        values = [trial.suggest_float(n, self.low, self.high, log=True) for n in self.names]
        return tuple(values) if self.per_joint else values[0]

    def value_of(self, params: Mapping[str, Any]) -> Any:
        """The config value for this dimension from a finished trial's ``params``."""
        if self.choices:
            return params[self.symbol]
        values = [float(params[n]) for n in self.names]
        return tuple(values) if self.per_joint else values[0]


# The switching gains, each named once: the config class that has the field -> its dimension.
GAINS: tuple[tuple[type[SlidingModeConfig], Dimension], ...] = (
    (SlidingModeConfig, Dimension("delta", "delta", 1e-3, 10.0, meaning="reaching margin [rad/s^2]")),
    (NFTSMCConfig, Dimension("eta", "lumped_bound", 1e-2, 50.0, meaning="bound on |Delta + N| [rad/s^2]")),
    (NFTSMCTDEConfig, Dimension("rho", "tde_error_bound", 1e-2, 50.0, meaning="bound on the TDE error [rad/s^2]")),
    (ProposedConfig, Dimension("varphi", "nn_error_bound", 1e-6, 1.0, meaning="bound on the NN error [rad/s^2]")),
)
# Tuned on request (--tune NAME,...).
EXTRAS: tuple[tuple[type[ControllerConfig], Dimension], ...] = (
    (ProposedConfig, Dimension("varpi", "varpi", 1e-2, 100.0, meaning="varpi = diag(...) (Eq. 45)")),
    (ProposedConfig, Dimension("nn_width", "nn_width", 0.1, 10.0, per_joint=False, meaning="Gaussian width b")),
    (ProposedConfig, Dimension("nn_learning_rate", "nn_learning_rate", 1e-2, 100.0, per_joint=False,
                               meaning="Lambda = lambda I")),
    (ControllerConfig, Dimension("initial_velocity", "initial_velocity", per_joint=False,
                                 choices=("zero", "reference"), meaning="velocity before a second sample")),
)


def sliding_mode_types() -> tuple[str, ...]:
    """The installed control laws whose config is a sliding-mode one (they have switching gains)."""
    return tuple(c for c in registry.controller_types() if issubclass(registry.config_class(c), SlidingModeConfig))


def check_controller(name: str, option: str = "--controller") -> str:
    """``name`` when it is an installed sliding-mode law (else ConfigError naming the allowed ones,
    or the registry's PluginError for a broken or ambiguous name)."""
    if name in registry.names():
        registry.get(name, option)
    allowed = sliding_mode_types()
    if name not in allowed:
        raise ConfigError(option, f"got {name!r}; expected one of the sliding-mode laws {', '.join(allowed)}")
    return name


def parse_ranges(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``--range SYMBOL=LOW:HIGH`` items as {symbol: (low, high)}, 0 < LOW < HIGH (log scale)."""
    known = [d.symbol for _, d in (*GAINS, *EXTRAS) if not d.choices]
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        symbol, sep, text = item.partition("=")
        low_text, colon, high_text = text.partition(":")
        if symbol not in known or not sep or not colon:
            raise ConfigError("--range", f"got {item!r}; expected SYMBOL=LOW:HIGH with SYMBOL in {', '.join(known)}")
        try:
            low, high = float(low_text), float(high_text)
        except ValueError:
            raise ConfigError("--range", f"got {item!r}; LOW and HIGH must be numbers") from None
        if not (0.0 < low < high and math.isfinite(high)):
            raise ConfigError("--range", f"got {item!r}; expected 0 < LOW < HIGH < inf (a log scale)")
        out[symbol] = (low, high)
    return out


def space_for(controller: str, extras: Sequence[str] = (), ranges: Mapping[str, tuple[float, float]] | None = None
              ) -> tuple[Dimension, ...]:
    """The dimensions tuned for ``controller``: its switching gains, then the ``extras`` asked for.

    An extra or a --range the law does not have is refused (ConfigError naming the option)."""
    cls = registry.config_class(check_controller(controller))
    dims = [d for owner, d in GAINS if issubclass(cls, owner)]
    available = {d.symbol: d for owner, d in EXTRAS if issubclass(cls, owner)}
    every = [d.symbol for _, d in EXTRAS]
    for name in extras:
        if name not in available:
            what = "not an extra of any law" if name not in every else f"not a parameter of {controller}"
            raise ConfigError("--tune", f"got {name!r} ({what}); expected a comma list of {', '.join(available)}")
        if name in (d.symbol for d in dims):
            raise ConfigError("--tune", f"got {name!r} twice; name each extra once")
        dims.append(available[name])
    for symbol, (low, high) in (ranges or {}).items():
        at = [i for i, d in enumerate(dims) if d.symbol == symbol]
        if not at:
            raise ConfigError("--range", f"{symbol} is not tuned for {controller}; tuned: "
                                         f"{', '.join(d.symbol for d in dims if not d.choices)}")
        dims[at[0]] = replace(dims[at[0]], low=low, high=high)
    return tuple(dims)


def suggest(trial: TrialLike, dims: Sequence[Dimension]) -> dict[str, Any]:
    """Controller overrides {field: value} of one trial."""
    return {d.field: d.suggest(trial) for d in dims}


def overrides_from(params: Mapping[str, Any], dims: Sequence[Dimension]) -> dict[str, Any]:
    """Controller overrides {field: value} of a finished trial's ``params``."""
    return {d.field: d.value_of(params) for d in dims}
