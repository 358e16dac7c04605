"""The contract between a control law and the nodes, engines and tools that run it.

A law is a plugin: an object :class:`ControllerPlugin` named in the entry-point group
``arm_controller.controllers`` (see :mod:`arm_controller.controllers.registry`). It gives
the law's config dataclass (parameter specs with :func:`arm_sim.params.param`), the names
of the internal terms it reports and a factory. The law itself (:class:`Controller`) has
``reset`` and ``step`` plus optional hooks; :class:`ControllerBase` gives every hook a
default, so no node or engine reaches into a law's attributes.

A law's math is best written once as a :class:`LawKernel`: ``pack(config, joints)``
makes its parameters (one float vector), ``initial(params)`` its state (a tuple of
arrays) and ``step(params, state, stamp_ns, q, reference, out)`` answers one sample, all
over joint vectors in the subset of Python numba compiles (:func:`arm_sim.jit.jit`).
:class:`CompiledController` is then the law for nodes and the in-process engine (a thin
wrapper calling that step), and the batch engine compiles the same step into its
parallel loop (after Drake's systems: stateless math, the state kept apart).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, cast

import numpy as np
import numpy.typing as npt

from arm_controller.controllers.base_config import ControllerConfig
from arm_controller.controllers.blocks.rbf import frobenius, weight_norm
from arm_controller.trajectories import ReferenceSample
from arm_sim.jit import preload

# One value per joint, in the order of the config's joint_names (n joints; the paper's arm has 2).
JointValues = tuple[float, ...]
FloatArray = npt.NDArray[np.float64]

# The internal terms the paper's four laws report, in this order (ControllerState.term_names).
PAPER_TERMS: tuple[str, ...] = ("sliding_surface", "u_eq", "u_nn", "u_tde", "u_r", "tde_estimate", "nn_output")


class ControlOutput(NamedTuple):
    """One control step over n joints. Torques in N m.

    ``terms`` holds the law's internal terms, term-major: (term 0 joint 1, ..., term 0
    joint n, term 1 joint 1, ...) in the order of the law's ``term_names``.
    """

    effort: JointValues  # U, the commanded torque (before backlash), one per joint
    dt: float  # seconds since the previous sample (0 on the first)
    velocity: JointValues  # v, the law's velocity estimate (backward difference of q)
    terms: tuple[float, ...]  # n per term name


def output_problem(out: object, term_count: int, joints: int = 2) -> str | None:
    """What a step returned that no engine may pass on (None: it keeps the contract).

    The one check of a law's output, made by every engine (in process, the batch engine's
    in-process fallback) and by the controller node before it publishes: a
    :class:`ControlOutput` with ``joints`` finite efforts, ``joints`` finite velocities and
    ``term_count`` (``joints`` per term name) numeric terms. The text says what was
    returned, e.g. ``returned a non-finite effort [nan, 0.0]``.
    """
    # The hot path of every engine: a few operations, no call per value for two joints.
    # 0 * x is 0 for a finite x and NaN for an infinite or NaN one (no overflow, unlike a
    # sum of the values).
    try:
        effort, _, velocity, terms = cast(Any, out)
        sum(terms)  # TypeError for a term that is not a number
        if len(terms) == term_count and len(effort) == joints and len(velocity) == joints:
            if joints == 2:
                (e0, e1), (v0, v1) = effort, velocity
                if _isfinite(0.0 * e0 + 0.0 * e1 + 0.0 * v0 + 0.0 * v1):
                    return None
            elif all(map(_isfinite, effort)) and all(map(_isfinite, velocity)):
                return None
    except (TypeError, ValueError):
        pass
    return _describe_problem(out, term_count, joints)


_isfinite = math.isfinite


def _show(value: object) -> str:
    text = repr(list(value)) if isinstance(value, tuple | list) else repr(value)
    text = " ".join(text.split())
    return text if len(text) <= 120 else text[:117] + "..."


def _article(name: str) -> str:
    return {"effort": "an ", "velocity": "a "}.get(name, "")


def _describe_problem(out: object, term_count: int, joints: int = 2) -> str:
    """The text of :func:`output_problem` for an output that failed its fast check."""
    fields = ("effort", "velocity", "terms")
    if not all(hasattr(out, f) for f in fields):
        return f"returned {_show(out)} (a {type(out).__name__}, expected a ControlOutput)"
    for name, size in (("effort", joints), ("velocity", joints), ("terms", term_count)):
        value = getattr(out, name)
        try:
            values = [float(x) for x in value]
        except (TypeError, ValueError):
            return f"returned {_article(name)}{name} {_show(value)} (expected {size} numbers)"
        if len(values) != size:
            unit = "one per joint" if name != "terms" else f"{joints} per term name (one per joint), term-major"
            return f"returned {_article(name)}{name} of {len(values)} values {_show(value)} (expected {size}, {unit})"
        if name != "terms" and not all(math.isfinite(x) for x in values):
            return f"returned a non-finite {name} {_show(values)}"
    return f"returned {_show(out)} (expected a ControlOutput)"  # not reached for a well-formed output


def law_failure(controller_type: str, stamp_ns: int, what: str) -> str:
    """One line: ``law 'pid' returned a non-finite effort [nan, 0.0] at t = 0.0120 s``."""
    return f"law {controller_type!r} {what} at t = {stamp_ns * 1e-9:.4f} s"


def law_raised(controller_type: str, stamp_ns: int, exc: BaseException) -> str:
    """One line for a step that raised: ``law 'x' raised RuntimeError: boom at t = 0.0120 s``."""
    message = " ".join(str(exc).split())
    if len(message) > 200:
        message = message[:197] + "..."
    return law_failure(controller_type, stamp_ns, f"raised {type(exc).__name__}" + (f": {message}" if message else ""))


class Controller(Protocol):
    """A control law: plain Python, no ROS. The in-process engine and the node both call it."""

    @property
    def controller_type(self) -> str:
        """The plugin's name."""
        ...

    @property
    def term_names(self) -> tuple[str, ...]:
        """Names of the internal terms each step reports (ControlOutput.terms), fixed for the law."""
        ...

    def reset(self) -> None:
        """Back to the state after construction (history, integrals, weights)."""
        ...

    def step(self, stamp_ns: int, position: JointValues, reference: ReferenceSample) -> ControlOutput:
        """Answer the state measured at ``stamp_ns`` (q, one value per joint) with reference ``reference``."""
        ...

    def sample_gap(self) -> None:
        """The stamps jumped (a lost link): forget the sample history, keep what was learnt."""
        ...

    def effort_limited(self, commanded: JointValues, sent: JointValues, position: JointValues,
                       velocity: JointValues) -> None:
        """``commanded`` was clamped to ``sent`` before it reached the arm."""
        ...

    def use_delay_time(self, delay_s: float, max_age_s: float) -> bool:
        """Define a time delay in seconds instead of samples; False if the law has none."""
        ...

    def reconfigure(self, config: Any, changed: frozenset[str]) -> bool:
        """Take ``config`` (whose ``changed`` fields differ) keeping the state; False: rebuild me."""
        ...

    def weights(self) -> list[float]:
        """Adaptive weights to record (ControllerState.nn_weights), flattened; empty if none."""
        ...

    def weight_norm(self) -> float:
        """Norm of :meth:`weights` (ControllerState.nn_weight_norm)."""
        ...


class ControllerBase:
    """Defaults of the optional hooks; a law may subclass it and override what it needs."""

    controller_type: str
    term_names: tuple[str, ...] = ()

    def preload(self) -> None:
        """Load compiled code ahead of the first sample (a node calls it at configuration); nothing by default."""

    def reset(self) -> None:
        """Nothing to forget (override in a law with state)."""

    def sample_gap(self) -> None:
        """Default: start over, as after construction."""
        self.reset()

    def effort_limited(self, commanded: JointValues, sent: JointValues, position: JointValues,
                       velocity: JointValues) -> None:
        """Default: nothing to amend."""

    def use_delay_time(self, delay_s: float, max_age_s: float) -> bool:
        """Default: the law has no time delay."""
        return False

    def reconfigure(self, config: Any, changed: frozenset[str]) -> bool:
        """Default: the law cannot take a new config in place (the node rebuilds it)."""
        return False

    def weights(self) -> list[float]:
        """Default: no weights to record."""
        return []

    def weight_norm(self) -> float:
        """Frobenius norm of :meth:`weights` (0 for none)."""
        return weight_norm(self.weights())


# Rows of a compiled step's ``out`` (rows x joints): the effort U, the velocity estimate v,
# then one row per term (ControlOutput.terms is ``out[OUT_TERMS:]`` flattened, term-major).
OUT_EFFORT, OUT_VELOCITY, OUT_TERMS = 0, 1, 2


@dataclass(frozen=True)
class LawKernel:
    """A law's math as data plus pure functions (see the module docstring).

    ``pack(config, joints)`` -> params (float vector); ``initial(params)`` -> state (a tuple
    of arrays); ``step(params, state, stamp_ns, q, reference, out) -> dt`` with
    ``reference`` the (3, joints) rows qd, qd', qd'' and ``out`` the (2 + terms, joints)
    rows of :data:`OUT_EFFORT`, :data:`OUT_VELOCITY`, :data:`OUT_TERMS`; dt < 0 means the
    stamp was not after the previous one (nothing changed). ``sample_gap(params, state)``
    forgets the sample history (None: start over from ``initial``); ``weights(params,
    state)`` gives the adaptive weights to record (an array, empty if none; None: no
    weights). ``structure`` lists the config fields a change of which needs a new state
    (the rest are taken in place by :meth:`CompiledController.reconfigure`).
    ``initial``, ``step``, ``sample_gap`` and ``weights`` are compiled
    (:func:`arm_sim.jit.jit`) for the batch engine; plain Python runs in process only.
    """

    pack: Callable[[Any, int], FloatArray]
    initial: Callable[[FloatArray], Any]
    step: Callable[..., float]
    sample_gap: Callable[[FloatArray, Any], None] | None = None
    weights: Callable[[FloatArray, Any], FloatArray] | None = None
    structure: frozenset[str] = field(default=frozenset({"joint_names"}))


class CompiledController(ControllerBase):
    """The :class:`Controller` of a :class:`LawKernel`: its params and state, and its step called per sample."""

    def __init__(self, config: Any, kernel: LawKernel, term_names: tuple[str, ...]) -> None:
        self.controller_type = config.controller_type
        if not type(self).term_names:  # a subclass may name its own terms (a wrapper of the step)
            self.term_names = term_names
        self.kernel = kernel
        self.joints = len(config.joint_names)
        self.config = config
        self.params = self._pack(config)
        self.state = kernel.initial(self.params)
        self.out = np.zeros((OUT_TERMS + len(term_names), self.joints))
        self._w: FloatArray | None = None  # the weights of the current state, once read

    def _pack(self, config: Any) -> FloatArray:
        """The params of ``config`` (a law with settings outside its config extends this)."""
        return self.kernel.pack(config, self.joints)

    def reset(self) -> None:
        """Back to the initial state (history, integrals, weights)."""
        self.state = self.kernel.initial(self.params)
        self._w = None

    def preload(self) -> None:
        """Load the compiled step and hooks for this law's arrays without running them (:func:`arm_sim.jit.preload`)."""
        q, reference = np.zeros(self.joints), np.zeros((3, self.joints))
        preload(self.kernel.step, self.params, self.state, 0, q, reference, self.out)
        for hook in (self.kernel.sample_gap, self.kernel.weights):
            if hook is not None:
                preload(hook, self.params, self.state)
        if self.kernel.weights is not None:  # and their norm, which /controller_state carries
            preload(frobenius, self.kernel.weights(self.params, self.state))

    def sample_gap(self) -> None:
        """Forget the sample history (the kernel's ``sample_gap``; without one, start over)."""
        if self.kernel.sample_gap is None:
            self.reset()
        else:
            self.kernel.sample_gap(self.params, self.state)
            self._w = None

    def reconfigure(self, config: Any, changed: frozenset[str]) -> bool:
        """New params in place, the state kept; False (rebuild me) for another type or a change of structure."""
        if type(config) is not type(self.config) or changed & self.kernel.structure:
            return False
        params = self._pack(config)
        if params.shape != self.params.shape:
            return False
        self.config, self.params = config, params
        self._w = None
        return True

    def compiled_loop(self) -> bool:
        """Whether an engine may run this law's steps in its compiled loop (the kernel's ``step`` on
        ``params`` and ``state``, no Python per step): the wrapper's ``step`` and ``advance`` are these."""
        return type(self).step is CompiledController.step and type(self).advance is CompiledController.advance

    def advance(self, stamp_ns: int, q: FloatArray, reference: FloatArray) -> FloatArray:
        """One sample on arrays (q: joints, reference: 3 x joints); returns ``out`` (reused next call)."""
        self._w = None
        dt = self.kernel.step(self.params, self.state, stamp_ns, q, reference, self.out)
        if dt < 0.0:
            raise ValueError(f"stamp {stamp_ns} ns is not after the previous sample's")
        self.dt = dt
        return self.out

    def step(self, stamp_ns: int, position: JointValues, reference: Any) -> ControlOutput:
        """U for the state measured at ``stamp_ns``; terms in ``term_names`` order."""
        out = self.advance(stamp_ns, np.asarray(position, dtype=float), np.asarray(reference, dtype=float))
        return ControlOutput(tuple(out[OUT_EFFORT].tolist()), self.dt, tuple(out[OUT_VELOCITY].tolist()),
                             tuple(out[OUT_TERMS:].ravel().tolist()))

    def _weights(self) -> FloatArray | None:
        # Read once per sample: a node records both the weights and their norm.
        if self.kernel.weights is None:
            return None
        if self._w is None:
            self._w = self.kernel.weights(self.params, self.state)
        return self._w

    def weights(self) -> list[float]:
        """The kernel's adaptive weights, flattened row-major; empty if none."""
        w = self._weights()
        return [] if w is None else w.ravel().tolist()  # type: ignore[no-any-return]

    def weight_norm(self) -> float:
        """Frobenius norm of the weights (0 for none)."""
        w = self._weights()
        return 0.0 if w is None else float(frobenius(w))


@dataclass(frozen=True)
class ControllerPlugin:
    """What an entry point of ``arm_controller.controllers`` names.

    ``name`` is the controller type (the entry point's name too), ``config_class`` its
    frozen config dataclass, ``factory`` builds the law from a parsed config,
    ``term_names`` the internal terms every step reports, ``label`` its name in tables
    and legends, ``defaults`` the YAML parameter file used when the config directory has
    no ``<name>.yaml``, ``rank`` its place in listings (then the name). ``kernel`` is the
    law's math (:class:`LawKernel`), which the batch engine compiles into its loop; None
    (the default), or a kernel numba cannot compile: the batch engine runs the law in
    process.
    """

    name: str
    config_class: type[ControllerConfig]
    factory: Callable[[Any], Controller]
    term_names: tuple[str, ...]
    label: str = ""
    defaults: str | None = None
    rank: int = 100
    kernel: LawKernel | None = None

    @property
    def title(self) -> str:
        """The label, or the name when there is none."""
        return self.label or self.name
