"""The enhanced dynamic model of the arm (paper Section 2, Eq. 26 and Section 4.1).

    M q'' + C q' + G + f(q') + d(t) + Up(t) = V(U)

with the true model M = (1 + e) M0, C = (1 + e) C0, G = (1 + e) G0 (e = 0.2), friction f,
bounded white noise d, payload Up and backlash V on the commanded torque U. The
controllers know only M0, C0, G0. Integration: fixed-step classical RK4, the applied
torque V and the noise sample d held over the step (zero-order hold), Up evaluated at
each RK4 stage time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from arm_sim.backlash import Backlash
from arm_sim.disturbance import UniformDisturbance
from arm_sim.dynamics import ArmParameters, ScaledModel
from arm_sim.errors import ArmControllerError
from arm_sim.params import ConfigError, param
from arm_sim.payload import NoPayload, Payload, SinusoidalPayload, SwitchedPayload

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


class ArmPlant:
    """The true arm, stepped at a fixed dt with the command held over the step."""

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        c = config
        self.model: ScaledModel = c.scaled(1.0 + c.model_error if c.enable_model_error else 1.0)
        self.dt = c.dt
        self._b = c.viscous_friction if c.enable_friction else 0.0
        self._qc = c.coulomb_friction if c.enable_friction else 0.0
        self.backlash = Backlash(c.backlash_width if c.enable_backlash else 0.0)
        self.disturbance = UniformDisturbance(
            c.disturbance_bound if c.enable_disturbance else (0.0, 0.0), c.seed
        )
        self.payload: Payload = NoPayload()
        if c.enable_payload and c.payload_mode == "switched":
            torque = (c.payload_scale * c.payload_torque[0], c.payload_scale * c.payload_torque[1])
            self.payload = SwitchedPayload(torque, c.payload_grasp, c.payload_release)
        elif c.enable_payload:
            self.payload = SinusoidalPayload(c.payload_amplitude, c.payload_frequency, c.payload_scale)
        self.reset()

    def reset(self, position: tuple[float, float] | None = None,
              velocity: tuple[float, float] | None = None) -> None:
        """Back to step 0 at ``position``/``velocity`` (default: the config's initial state)."""
        q = self.config.initial_position if position is None else position
        v = self.config.initial_velocity if velocity is None else velocity
        self.state: State = (q[0], q[1], v[0], v[1])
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
        return self._acceleration(x, tau1 - up1, tau2 - up2)

    def _acceleration(self, x: State, f1: float, f2: float) -> tuple[float, float]:
        """q'' = M^-1 (f - C q' - G - friction) with f = V - d - Up known for the stage.

        The hot path of the simulation (4 calls a step): friction (arm_sim.friction) and the
        2x2 solve (dynamics.solve2) are written out here; tests check them against both.
        """
        q1, q2, v1, v2 = x
        m11, m12, m22, n1, n2 = self.model.terms(q1, q2, v1, v2)
        b, qc = self._b, self._qc
        r1 = f1 - n1 - (b * v1 + qc if v1 > 0.0 else b * v1 - qc if v1 < 0.0 else 0.0)
        r2 = f2 - n2 - (b * v2 + qc if v2 > 0.0 else b * v2 - qc if v2 < 0.0 else 0.0)
        inv_det = 1.0 / (m11 * m22 - m12 * m12)
        return (m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det

    def step(self, command: tuple[float, float]) -> State:
        """Apply ``command`` (torque U before backlash) for one dt; return the new state."""
        v_1, v_2 = self.applied = self.backlash(command)
        d1, d2 = self.disturbance.next()
        tau1, tau2 = v_1 - d1, v_2 - d2
        h = self.dt
        hh = 0.5 * h
        t = self.time
        acc = self._acceleration
        payload = self.payload.torque
        try:
            # Up at the three distinct RK4 stage times t, t + h/2, t + h.
            p0, pm, p1 = payload(t), payload(t + hh), payload(t + h)
            q1, q2, w1, w2 = self.state
            a1, a2 = acc(self.state, tau1 - p0[0], tau2 - p0[1])
            x2 = (q1 + hh * w1, q2 + hh * w2, w1 + hh * a1, w2 + hh * a2)
            b1, b2 = acc(x2, tau1 - pm[0], tau2 - pm[1])
            x3 = (q1 + hh * x2[2], q2 + hh * x2[3], w1 + hh * b1, w2 + hh * b2)
            c1, c2 = acc(x3, tau1 - pm[0], tau2 - pm[1])
            x4 = (q1 + h * x3[2], q2 + h * x3[3], w1 + h * c1, w2 + h * c2)
            e1, e2 = acc(x4, tau1 - p1[0], tau2 - p1[1])
            s = h / 6.0
            new = (
                q1 + s * (w1 + 2.0 * x2[2] + 2.0 * x3[2] + x4[2]),
                q2 + s * (w2 + 2.0 * x2[3] + 2.0 * x3[3] + x4[3]),
                w1 + s * (a1 + 2.0 * b1 + 2.0 * c1 + e1),
                w2 + s * (a2 + 2.0 * b2 + 2.0 * c2 + e2),
            )
        except (ValueError, OverflowError, ZeroDivisionError):
            # An infinite intermediate (math.cos(inf) is a ValueError) or an overflow: the
            # same failure as a non-finite result, reported the same way.
            new = (math.nan,) * 4
        if not (math.isfinite(new[0]) and math.isfinite(new[1])
                and math.isfinite(new[2]) and math.isfinite(new[3])):
            raise SimulationDiverged(f"plant state became non-finite at t = {self.time + h:.4f} s")
        self.state = new
        self.step_index += 1
        return new

    def energy(self) -> float:
        """Kinetic plus potential energy of the true model [J] (for energy-balance checks)."""
        q1, q2, v1, v2 = self.state
        m11, m12, m22, _, _ = self.model.terms(q1, q2, 0.0, 0.0)
        kinetic = 0.5 * (m11 * v1 * v1 + 2.0 * m12 * v1 * v2 + m22 * v2 * v2)
        return kinetic + self.model.potential_energy(q1, q2)
