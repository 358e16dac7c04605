"""The enhanced dynamic model of the arm (paper Section 2, Eq. 26 and Section 4.1).

    M q'' + C q' + G + f(q') + d(t) + Up(t) = V(U)

with the true model M = (1 + e) M0, C = (1 + e) C0, G = (1 + e) G0 (e = 0.2), friction f,
bounded white noise d, payload Up and backlash V on the commanded torque U. The
controllers know only M0, C0, G0. Integration: fixed-step classical RK4, the applied
torque V and the noise sample d held over the step (zero-order hold), Up evaluated at
each RK4 stage time.

The math is pure functions over arrays (:func:`acceleration`, :func:`integrate`,
:func:`advance`, compiled by :mod:`arm_sim.jit`) on the parameters :func:`pack` makes of
a :class:`PlantConfig`; :class:`ArmPlant` holds the state for Python callers and the
batch engine calls the same functions in its loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from arm_sim import payload as payloads
from arm_sim.backlash import Backlash, play_joints
from arm_sim.disturbance import UniformDisturbance
from arm_sim.dynamics import N_COEFFICIENTS, ArmParameters, ScaledModel, model_terms
from arm_sim.errors import ArmControllerError
from arm_sim.friction import friction
from arm_sim.jit import jit
from arm_sim.params import ConfigError, param
from arm_sim.payload import NoPayload, Payload, SinusoidalPayload, SwitchedPayload, payload_torque

FloatArray = npt.NDArray[np.float64]

State = tuple[float, float, float, float]  # q1, q2, q1', q2'


class SimulationDiverged(ArmControllerError, RuntimeError):
    """The plant state became non-finite."""


@dataclass(frozen=True)
class PlantConfig(ArmParameters):
    """Parameters of the simulated arm; defaults are the paper's (Table 1, Section 4.1)."""

    dt: float = field(
        default=1.0e-4,
        metadata=param("Integration step [s]; a whole number of ns", minimum=1e-6, maximum=0.01),
    )
    duration: float = field(
        default=10.0,
        metadata=param("Length of a run [s] (the graph plant stops after it)", minimum=0.0, minimum_open=True),
    )
    seed: int = field(default=0, metadata=param("Seed of the disturbance generator", minimum=0))
    model_error: float = field(
        default=0.2,
        metadata=param("Relative model error e: M = (1 + e) M0, same for C and G", minimum=-0.9, maximum=10.0),
    )
    viscous_friction: float = field(default=0.3, metadata=param("Viscous friction B [N m s/rad]", minimum=0.0))
    coulomb_friction: float = field(default=0.285, metadata=param("Coulomb friction Qc [N m]", minimum=0.0))
    disturbance_bound: tuple[float, float] = field(
        default=(0.01, 0.01),
        metadata=param("Bound of the uniform white-noise disturbance d per joint [N m]", minimum=0.0, length=2),
    )
    payload_amplitude: tuple[float, float] = field(
        default=(0.5, 0.3), metadata=param("Payload torque amplitude per joint [N m]", length=2)
    )
    payload_frequency: float = field(default=1.0, metadata=param("Payload angular frequency [rad/s]", minimum=0.0))
    payload_scale: float = field(default=1.0, metadata=param("Multiplier on the payload torque", minimum=0.0))
    # Pick and place (after the paper's Fig. 2): a constant torque from grasp to release.
    payload_mode: str = field(
        default="sinusoidal",
        metadata=param("Payload: sinusoidal (paper) or switched (payload_torque from grasp to release)",
                       choices=("sinusoidal", "switched")),
    )
    payload_torque: tuple[float, float] = field(
        default=(1.0, 0.5), metadata=param("Switched payload torque per joint [N m]", length=2)
    )
    payload_grasp: float = field(default=1.0, metadata=param("Switched payload: grasp time [s]", minimum=0.0))
    payload_release: float = field(default=5.5, metadata=param("Switched payload: release time [s]", minimum=0.0))
    backlash_width: float = field(default=0.1, metadata=param("Backlash band width b [N m] (Eq. 12)", minimum=0.0))
    enable_model_error: bool = field(default=True, metadata=param("Apply the model error"))
    enable_friction: bool = field(default=True, metadata=param("Apply friction"))
    enable_disturbance: bool = field(default=True, metadata=param("Apply the white-noise disturbance"))
    enable_payload: bool = field(default=True, metadata=param("Apply the payload torque"))
    enable_backlash: bool = field(default=True, metadata=param("Apply backlash to the command"))
    initial_position: tuple[float, float] = field(
        default=(0.0, 0.0), metadata=param("q(0) [rad] (the experiment starts on the reference)", length=2)
    )
    initial_velocity: tuple[float, float] = field(
        default=(0.0, 0.0), metadata=param("q'(0) [rad/s]", length=2)
    )

    @property
    def dt_ns(self) -> int:
        """The step in nanoseconds (``dt`` is a whole number of them)."""
        return round(self.dt * 1e9)

    @property
    def steps(self) -> int:
        """Number of control steps in a run of ``duration``."""
        return round(self.duration / self.dt)

    def validate(self) -> None:
        """Relations between fields: dt in whole ns, lc within l, payload times in order."""
        if abs(self.dt * 1e9 - self.dt_ns) > 1e-6:
            raise ConfigError("dt", f"got {self.dt!r}; expected a whole number of nanoseconds")
        if self.lc1 > self.l1:
            raise ConfigError("lc1", f"got {self.lc1!r}; expected a value in [0, l1 = {self.l1}]")
        if self.lc2 > self.l2:
            raise ConfigError("lc2", f"got {self.lc2!r}; expected a value in [0, l2 = {self.l2}]")
        if self.payload_release < self.payload_grasp:
            raise ConfigError(
                "payload_release", f"got {self.payload_release!r}; expected >= payload_grasp = {self.payload_grasp}"
            )


# Layout of the plant's parameter vector (pack).
P_DT = 0
P_MODEL = 1  # N_COEFFICIENTS values: a, b, d, g1, g2 of the true model (dynamics.ScaledModel)
P_VISCOUS = P_MODEL + N_COEFFICIENTS
P_COULOMB = P_VISCOUS + 1
P_HALF_WIDTH = P_COULOMB + 1
P_PAYLOAD_KIND = P_HALF_WIDTH + 1  # payload.NONE, SINUSOIDAL or SWITCHED
P_PAYLOAD = P_PAYLOAD_KIND + 1  # payload.N_PARAMETERS values
N_PARAMETERS = P_PAYLOAD + payloads.N_PARAMETERS


def true_model(config: PlantConfig) -> ScaledModel:
    """M = (1 + e) M0 and the same for C and G (or the nominal model without model error)."""
    return config.scaled(1.0 + config.model_error if config.enable_model_error else 1.0)


def make_payload(config: PlantConfig) -> Payload:
    """The payload the config asks for."""
    c = config
    if c.enable_payload and c.payload_mode == "switched":
        return SwitchedPayload((c.payload_scale * c.payload_torque[0], c.payload_scale * c.payload_torque[1]),
                               c.payload_grasp, c.payload_release)
    if c.enable_payload:
        return SinusoidalPayload(c.payload_amplitude, c.payload_frequency, c.payload_scale)
    return NoPayload()


def pack(config: PlantConfig) -> FloatArray:
    """The parameter vector of :func:`advance` (layout ``P_*``)."""
    c = config
    p = np.zeros(N_PARAMETERS)
    p[P_DT] = c.dt
    p[P_MODEL:P_MODEL + N_COEFFICIENTS] = true_model(c).coefficients
    p[P_VISCOUS] = c.viscous_friction if c.enable_friction else 0.0
    p[P_COULOMB] = c.coulomb_friction if c.enable_friction else 0.0
    p[P_HALF_WIDTH] = 0.5 * (c.backlash_width if c.enable_backlash else 0.0)
    load = make_payload(c)
    p[P_PAYLOAD_KIND] = load.kind
    p[P_PAYLOAD:P_PAYLOAD + payloads.N_PARAMETERS] = load.parameters
    return p


@jit
def acceleration(p: FloatArray, q1: float, q2: float, v1: float, v2: float, f1: float, f2: float
                 ) -> tuple[float, float]:
    """q'' = M^-1 (f - C q' - G - friction) with f = V - d - Up known for the stage (2x2 Cramer)."""
    m11, m12, m22, n1, n2 = model_terms(p[P_MODEL:P_MODEL + N_COEFFICIENTS], q1, q2, v1, v2)
    b, qc = p[P_VISCOUS], p[P_COULOMB]
    r1 = f1 - n1 - friction(v1, b, qc)
    r2 = f2 - n2 - friction(v2, b, qc)
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det


@jit
def integrate(p: FloatArray, k: int, x: FloatArray, tau1: float, tau2: float) -> bool:
    """One RK4 step over [t_k, t_k+1] of ``x = [q1, q2, q1', q2']`` with ``tau = V - d`` held.

    Up is evaluated at the three distinct stage times t, t + h/2, t + h. ``x`` is updated
    in place; False (``x`` unchanged) when the new state is not finite.
    """
    h = p[P_DT]
    hh = 0.5 * h
    t = k * h
    kind = int(p[P_PAYLOAD_KIND])
    load = p[P_PAYLOAD:P_PAYLOAD + 4]
    p00, p01 = payload_torque(kind, load, t)
    pm0, pm1 = payload_torque(kind, load, t + hh)
    p10, p11 = payload_torque(kind, load, t + h)
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    a1, a2 = acceleration(p, q1, q2, w1, w2, tau1 - p00, tau2 - p01)
    x2q1, x2q2, x2w1, x2w2 = q1 + hh * w1, q2 + hh * w2, w1 + hh * a1, w2 + hh * a2
    b1, b2 = acceleration(p, x2q1, x2q2, x2w1, x2w2, tau1 - pm0, tau2 - pm1)
    x3q1, x3q2, x3w1, x3w2 = q1 + hh * x2w1, q2 + hh * x2w2, w1 + hh * b1, w2 + hh * b2
    c1, c2 = acceleration(p, x3q1, x3q2, x3w1, x3w2, tau1 - pm0, tau2 - pm1)
    x4q1, x4q2, x4w1, x4w2 = q1 + h * x3w1, q2 + h * x3w2, w1 + h * c1, w2 + h * c2
    e1, e2 = acceleration(p, x4q1, x4q2, x4w1, x4w2, tau1 - p10, tau2 - p11)
    s = h / 6.0
    n0 = q1 + s * (w1 + 2.0 * x2w1 + 2.0 * x3w1 + x4w1)
    n1 = q2 + s * (w2 + 2.0 * x2w2 + 2.0 * x3w2 + x4w2)
    n2 = w1 + s * (a1 + 2.0 * b1 + 2.0 * c1 + e1)
    n3 = w2 + s * (a2 + 2.0 * b2 + 2.0 * c2 + e2)
    if not (math.isfinite(n0) and math.isfinite(n1) and math.isfinite(n2) and math.isfinite(n3)):
        return False
    x[0], x[1], x[2], x[3] = n0, n1, n2, n3
    return True


@jit
def advance(p: FloatArray, k: int, x: FloatArray, applied: FloatArray, command: FloatArray,
            d1: float, d2: float) -> bool:
    """Step k of the plant: backlash V from the command U (``applied`` holds V), then RK4 with V - d held."""
    play_joints(command, p[P_HALF_WIDTH], applied)
    return integrate(p, k, x, applied[0] - d1, applied[1] - d2)


class ArmPlant:
    """The true arm, stepped at a fixed dt with the command held over the step."""

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        c = config
        self.model: ScaledModel = true_model(c)
        self.dt = c.dt
        self.parameters = pack(c)
        self.backlash = Backlash(c.backlash_width if c.enable_backlash else 0.0)
        self.disturbance = UniformDisturbance(
            c.disturbance_bound if c.enable_disturbance else (0.0, 0.0), c.seed
        )
        self.payload: Payload = make_payload(c)
        self.x: FloatArray = np.zeros(4)
        self.reset()

    def reset(self, position: tuple[float, float] | None = None,
              velocity: tuple[float, float] | None = None) -> None:
        """Back to step 0 at ``position``/``velocity`` (default: the config's initial state)."""
        q = self.config.initial_position if position is None else position
        v = self.config.initial_velocity if velocity is None else velocity
        self.x[:] = (q[0], q[1], v[0], v[1])
        self.state: State = (float(q[0]), float(q[1]), float(v[0]), float(v[1]))
        self.step_index = 0
        self.applied: tuple[float, float] = (0.0, 0.0)  # V of the last step [N m]
        self.backlash.reset()
        self.disturbance.reset()

    @property
    def time(self) -> float:
        """Simulated time of the current step [s]."""
        return self.step_index * self.dt

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current step [ns]: step index times dt, exact."""
        return self.step_index * self.config.dt_ns

    def acceleration(self, t: float, x: State, tau1: float, tau2: float) -> tuple[float, float]:
        """q'' = M^-1 (tau - C q' - G - f - Up(t)), tau = V - d."""
        up1, up2 = self.payload.torque(t)
        return acceleration(self.parameters, x[0], x[1], x[2], x[3], tau1 - up1, tau2 - up2)  # type: ignore[no-any-return]

    def step(self, command: npt.ArrayLike) -> State:
        """Apply ``command`` (torque U before backlash) for one dt; return the new state."""
        d1, d2 = self.disturbance.next()
        u = np.asarray(command, dtype=float)
        try:
            ok = advance(self.parameters, self.step_index, self.x, self.backlash.output, u, d1, d2)
        except (ValueError, OverflowError, ZeroDivisionError):
            # Python speed (NUMBA_DISABLE_JIT): an infinite intermediate (math.cos(inf) is a
            # ValueError) or an overflow is the same failure as a non-finite result.
            ok = False
            self.x[:] = self.state
        out = self.backlash.output
        self.applied = (float(out[0]), float(out[1]))
        if not ok:
            raise SimulationDiverged(f"plant state became non-finite at t = {self.time + self.dt:.4f} s")
        x = self.x
        self.state = new = (float(x[0]), float(x[1]), float(x[2]), float(x[3]))
        self.step_index += 1
        return new

    def energy(self) -> float:
        """Kinetic plus potential energy of the true model [J] (for energy-balance checks)."""
        q1, q2, v1, v2 = self.state
        m11, m12, m22, _, _ = self.model.terms(q1, q2, 0.0, 0.0)
        kinetic = 0.5 * (m11 * v1 * v1 + 2.0 * m12 * v1 * v2 + m22 * v2 * v2)
        return kinetic + self.model.potential_energy(q1, q2)
