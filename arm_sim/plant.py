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

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from arm_sim import chain as chains
from arm_sim import model
from arm_sim import payload as payloads
from arm_sim.backlash import Backlash, play_joints
from arm_sim.disturbance import UniformDisturbance
from arm_sim.dynamics import N_COEFFICIENTS, ArmParameters, ScaledModel, model_terms
from arm_sim.errors import ArmControllerError
from arm_sim.friction import friction
from arm_sim.jit import borrowed, held, jit, jit_boundary
from arm_sim.params import ConfigError, check_joint_lengths, param
from arm_sim.payload import NoPayload, Payload, SinusoidalPayload, SwitchedPayload, payload_joint, payload_torque

FloatArray = npt.NDArray[np.float64]

State = tuple[float, ...]  # q_1 .. q_n, q_1' .. q_n'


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
    disturbance_bound: tuple[float, ...] = field(
        default=(0.01, 0.01),
        metadata=param("Bound of the uniform white-noise disturbance d per joint [N m]", minimum=0.0, per_joint=True),
    )
    payload_amplitude: tuple[float, ...] = field(
        default=(0.5, 0.3), metadata=param("Payload torque amplitude per joint [N m]", per_joint=True)
    )
    payload_frequency: float = field(default=1.0, metadata=param("Payload angular frequency [rad/s]", minimum=0.0))
    payload_scale: float = field(default=1.0, metadata=param("Multiplier on the payload torque", minimum=0.0))
    # Pick and place (after the paper's Fig. 2): a constant torque from grasp to release.
    payload_mode: str = field(
        default="sinusoidal",
        metadata=param("Payload: sinusoidal (paper) or switched (payload_torque from grasp to release)",
                       choices=("sinusoidal", "switched")),
    )
    payload_torque: tuple[float, ...] = field(
        default=(1.0, 0.5), metadata=param("Switched payload torque per joint [N m]", per_joint=True)
    )
    payload_grasp: float = field(default=1.0, metadata=param("Switched payload: grasp time [s]", minimum=0.0))
    payload_release: float = field(default=5.5, metadata=param("Switched payload: release time [s]", minimum=0.0))
    backlash_width: float = field(default=0.1, metadata=param("Backlash band width b [N m] (Eq. 12)", minimum=0.0))
    enable_model_error: bool = field(default=True, metadata=param("Apply the model error"))
    enable_friction: bool = field(default=True, metadata=param("Apply friction"))
    enable_disturbance: bool = field(default=True, metadata=param("Apply the white-noise disturbance"))
    enable_payload: bool = field(default=True, metadata=param("Apply the payload torque"))
    enable_backlash: bool = field(default=True, metadata=param("Apply backlash to the command"))
    initial_position: tuple[float, ...] = field(
        default=(0.0, 0.0), metadata=param("q(0) [rad] (the experiment starts on the reference)", per_joint=True)
    )
    initial_velocity: tuple[float, ...] = field(
        default=(0.0, 0.0), metadata=param("q'(0) [rad/s]", per_joint=True)
    )

    @property
    def dt_ns(self) -> int:
        """The step in nanoseconds (``dt`` is a whole number of them)."""
        return round(self.dt * 1e9)

    @property
    def steps(self) -> int:
        """Number of control steps in a run of ``duration``."""
        return round(self.duration / self.dt)

    @property
    def joints(self) -> int:
        """The number of joints of the arm (2 for the paper's; a URDF's joints)."""
        return model.joints(self)

    def start(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """q(0) and q'(0), one value per joint; the default (0, 0) is the arm at rest at zero, whatever its joints."""
        n = self.joints
        rest = (0.0,) * n

        def given(values: tuple[float, ...]) -> tuple[float, ...]:
            return rest if len(values) != n and not any(values) else tuple(values)

        return given(self.initial_position), given(self.initial_velocity)

    def validate(self) -> None:
        """Relations between fields: dt in whole ns, lc within l, payload times in order, one value per joint."""
        if abs(self.dt * 1e9 - self.dt_ns) > 1e-6:
            raise ConfigError("dt", f"got {self.dt!r}; expected a whole number of nanoseconds")
        if self.lc1 > self.l1:
            raise ConfigError("lc1", f"got {self.lc1!r}; expected a value in [0, l1 = {self.l1}]")
        if self.lc2 > self.l2:
            raise ConfigError("lc2", f"got {self.lc2!r}; expected a value in [0, l2 = {self.l2}]")
        q0, v0 = self.start()
        check_joint_lengths(dataclasses.replace(self, initial_position=q0, initial_velocity=v0), self.joints)
        if self.payload_release < self.payload_grasp:
            raise ConfigError(
                "payload_release", f"got {self.payload_release!r}; expected >= payload_grasp = {self.payload_grasp}"
            )


# Layout of the plant's parameter vector (pack): scalars, the payload (amplitudes per joint,
# then two numbers), the true model (arm_sim.model's vector). For the paper's arm (two joints,
# closed form) the offsets are constants: its model's coefficients sit at P_MODEL.
P_DT = 0
P_VISCOUS = 1
P_COULOMB = 2
P_HALF_WIDTH = 3
P_PAYLOAD_KIND = 4  # payload.NONE, SINUSOIDAL or SWITCHED
P_JOINTS = 5
P_PAYLOAD = 6  # payloads.parameter_count(joints) values
P_ARM = P_PAYLOAD + payloads.N_PARAMETERS  # the model vector, for two joints
P_MODEL = P_ARM + model.HEADER  # N_COEFFICIENTS values: a, b, d, g1, g2 of the true model (dynamics.ScaledModel)
N_PARAMETERS = P_MODEL + N_COEFFICIENTS  # of the paper's arm


def true_model(config: PlantConfig) -> ScaledModel:
    """M = (1 + e) M0 and the same for C and G (or the nominal model without model error)."""
    return config.scaled(model_factor(config))


def model_factor(config: PlantConfig) -> float:
    """1 + e, or 1 without model error."""
    return 1.0 + config.model_error if config.enable_model_error else 1.0


def make_payload(config: PlantConfig) -> Payload:
    """The payload the config asks for."""
    c = config
    if c.enable_payload and c.payload_mode == "switched":
        return SwitchedPayload(tuple(c.payload_scale * x for x in c.payload_torque), c.payload_grasp,
                               c.payload_release)
    if c.enable_payload:
        return SinusoidalPayload(c.payload_amplitude, c.payload_frequency, c.payload_scale)
    return NoPayload(c.joints)


def pack(config: PlantConfig) -> FloatArray:
    """The parameter vector of :func:`advance` (layout ``P_*``)."""
    c = config
    n = c.joints
    load = make_payload(c)
    arm = model.pack(c, model_factor(c))
    p = np.zeros(P_PAYLOAD + payloads.parameter_count(n) + arm.shape[0])
    p[P_DT] = c.dt
    p[P_VISCOUS] = c.viscous_friction if c.enable_friction else 0.0
    p[P_COULOMB] = c.coulomb_friction if c.enable_friction else 0.0
    p[P_HALF_WIDTH] = 0.5 * (c.backlash_width if c.enable_backlash else 0.0)
    p[P_PAYLOAD_KIND] = load.kind
    p[P_JOINTS] = n
    p[P_PAYLOAD:P_PAYLOAD + payloads.parameter_count(n)] = load.parameters
    p[P_PAYLOAD + payloads.parameter_count(n):] = arm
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


@jit_boundary
def chain_acceleration(p: FloatArray, q: FloatArray, v: FloatArray, f: FloatArray, mass: FloatArray,
                       bias: FloatArray, out: FloatArray, work: FloatArray) -> None:
    """``out`` = q'' = M^-1 (f - C q' - G - friction) of any arm (arm_sim.model), f = V - d - Up known for
    the stage; ``mass`` (n x n), ``bias`` (n) and ``work`` (:func:`arm_sim.model.work_size`) are scratch."""
    n = q.shape[0]
    m = p[P_PAYLOAD + payloads.parameter_count(n):]
    b, qc = p[P_VISCOUS], p[P_COULOMB]
    model.mass_and_bias(m, q, v, mass, bias, work)
    for j in range(n):
        bias[j] = f[j] - bias[j] - friction(v[j], b, qc)
    model.solve(m, mass, bias, out, work)


@jit
def _stage_force(p: FloatArray, tau: FloatArray, t: float, f: FloatArray) -> None:
    n = tau.shape[0]
    kind = int(p[P_PAYLOAD_KIND])
    load = p[P_PAYLOAD:P_PAYLOAD + payloads.parameter_count(n)]
    for j in range(n):
        f[j] = tau[j] - payload_joint(kind, load, t, j, n)


@jit_boundary
def integrate_joints(p: FloatArray, k: int, x: FloatArray, applied: FloatArray, d: FloatArray) -> bool:
    """:func:`integrate` for any arm: one RK4 step of ``x = [q, q']`` (n joints each) with ``tau = V - d`` held.

    One scratch array for the step, its stages and the model's work, borrowed (an allocation,
    and each view's and call's atomic reference count, cost more than a body's arithmetic:
    this is the hot path of every arm)."""
    n = applied.shape[0]
    h = p[P_DT]
    hh = 0.5 * h
    t = k * h
    owner = np.empty((n + 13) * n + chains.work_size(n))
    scratch = borrowed(owner)  # its views and the calls that take them count no references
    mass = scratch[:n * n].reshape((n, n))
    rows = scratch[n * n:(n + 13) * n].reshape((13, n))  # then 13 vectors of n
    bias, f, a1, b1, c1, e1, sq = rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6]
    x2w, x3w, x4w, nq, nw, tau = rows[7], rows[8], rows[9], rows[10], rows[11], rows[12]
    work = scratch[(n + 13) * n:]
    for j in range(n):
        tau[j] = applied[j] - d[j]
    q, w = x[:n], x[n:]  # read only until the step is taken
    _stage_force(p, tau, t, f)
    chain_acceleration(p, q, w, f, mass, bias, a1, work)
    for j in range(n):
        sq[j] = q[j] + hh * w[j]
        x2w[j] = w[j] + hh * a1[j]
    _stage_force(p, tau, t + hh, f)
    chain_acceleration(p, sq, x2w, f, mass, bias, b1, work)
    for j in range(n):
        sq[j] = q[j] + hh * x2w[j]
        x3w[j] = w[j] + hh * b1[j]
    chain_acceleration(p, sq, x3w, f, mass, bias, c1, work)
    for j in range(n):
        sq[j] = q[j] + h * x3w[j]
        x4w[j] = w[j] + h * c1[j]
    _stage_force(p, tau, t + h, f)
    chain_acceleration(p, sq, x4w, f, mass, bias, e1, work)
    s = h / 6.0
    finite = True
    for j in range(n):
        nq[j] = q[j] + s * (w[j] + 2.0 * x2w[j] + 2.0 * x3w[j] + x4w[j])
        nw[j] = w[j] + s * (a1[j] + 2.0 * b1[j] + 2.0 * c1[j] + e1[j])
        if not (math.isfinite(nq[j]) and math.isfinite(nw[j])):
            finite = False
            break
    if finite:
        for j in range(n):
            x[j] = nq[j]
            x[n + j] = nw[j]
    held(owner)  # the views above borrow its memory: it is freed after this line, not after their creation
    return finite


@jit
def advance(p: FloatArray, k: int, x: FloatArray, applied: FloatArray, command: FloatArray,
            d: FloatArray) -> bool:
    """Step k of the plant: backlash V from the command U (``applied`` holds V), then RK4 with V - d held.

    The paper's arm (closed form) integrates by :func:`integrate`, any other by :func:`integrate_joints`."""
    play_joints(command, p[P_HALF_WIDTH], applied)
    if int(p[P_JOINTS]) == model.PAPER_JOINTS and p[P_ARM] == model.CLOSED_FORM:
        return integrate(p, k, x, applied[0] - d[0], applied[1] - d[1])
    return integrate_joints(p, k, x, applied, d)


class ArmPlant:
    """The true arm, stepped at a fixed dt with the command held over the step."""

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        c = config
        self.joints = n = c.joints
        self.chain = model.chain_of(c)  # None: the paper's arm in closed form
        self.model: ScaledModel = true_model(c)  # the closed form's (ignored for a chain)
        self.dt = c.dt
        self.parameters = pack(c)
        self.backlash = Backlash(c.backlash_width if c.enable_backlash else 0.0, n)
        self.disturbance = UniformDisturbance(
            c.disturbance_bound if c.enable_disturbance else (0.0,) * n, c.seed
        )
        self.payload: Payload = make_payload(c)
        self.x: FloatArray = np.zeros(2 * n)
        self._d: FloatArray = np.zeros(n)
        self.reset()

    def reset(self, position: tuple[float, ...] | None = None,
              velocity: tuple[float, ...] | None = None) -> None:
        """Back to step 0 at ``position``/``velocity`` (default: the config's initial state)."""
        q0, v0 = self.config.start()
        q = q0 if position is None else position
        v = v0 if velocity is None else velocity
        self.x[:] = (*q, *v)
        self.state: State = tuple(float(x) for x in self.x)
        self.step_index = 0
        self.applied: tuple[float, ...] = (0.0,) * self.joints  # V of the last step [N m]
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
        """q'' = M^-1 (tau - C q' - G - f - Up(t)), tau = V - d (the paper's arm)."""
        up1, up2 = self.payload.torque(t)[:2]
        return acceleration(self.parameters, x[0], x[1], x[2], x[3], tau1 - up1, tau2 - up2)  # type: ignore[no-any-return]

    def step(self, command: npt.ArrayLike) -> State:
        """Apply ``command`` (torque U before backlash) for one dt; return the new state."""
        self._d[:] = self.disturbance.next()
        u = np.asarray(command, dtype=float)
        try:
            ok = advance(self.parameters, self.step_index, self.x, self.backlash.output, u, self._d)
        except (ValueError, OverflowError, ZeroDivisionError):
            # Python speed (NUMBA_DISABLE_JIT): an infinite intermediate (math.cos(inf) is a
            # ValueError) or an overflow is the same failure as a non-finite result.
            ok = False
            self.x[:] = self.state
        self.applied = tuple(self.backlash.output.tolist())
        if not ok:
            raise SimulationDiverged(f"plant state became non-finite at t = {self.time + self.dt:.4f} s")
        self.state = new = tuple(self.x.tolist())
        self.step_index += 1
        return new

    def energy(self) -> float:
        """Kinetic plus potential energy of the true model [J] (for energy-balance checks)."""
        if self.chain is None:
            q1, q2, v1, v2 = self.state
            m11, m12, m22, _, _ = self.model.terms(q1, q2, 0.0, 0.0)
            kinetic = 0.5 * (m11 * v1 * v1 + 2.0 * m12 * v1 * v2 + m22 * v2 * v2)
            return kinetic + self.model.potential_energy(q1, q2)
        n = self.joints
        q, v = self.x[:n].copy(), self.x[n:].copy()
        m = self.parameters[P_PAYLOAD + payloads.parameter_count(n):]
        mass, bias = np.empty((n, n)), np.empty(n)
        model.mass_and_bias(m, q, np.zeros(n), mass, bias, np.empty(model.work_size(m)))
        return 0.5 * float(v @ mass @ v) + model.potential_energy(m, q)
