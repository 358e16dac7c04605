"""What every control law returns and how an engine or node talks to it."""

from __future__ import annotations

from typing import NamedTuple, Protocol

from arm_controller.trajectories import ReferenceSample

Pair = tuple[float, float]
ZERO: Pair = (0.0, 0.0)


class ControlOutput(NamedTuple):
    """One control step. Torques in N m; the effort parts add up to ``effort``."""

    effort: Pair  # U, the commanded torque (before backlash)
    dt: float  # seconds since the previous sample (0 on the first)
    velocity: Pair  # v, backward difference of q
    sliding_surface: Pair  # s, Eq. 28 (zero for PID)
    u_eq: Pair  # equivalent control (PID: the whole PID torque)
    u_nn: Pair  # -M0 N_hat
    u_tde: Pair  # -M0 Delta_hat
    u_r: Pair  # -M0 k sign(s)
    tde_estimate: Pair  # Delta_hat [rad/s^2]
    nn_output: Pair  # N_hat [rad/s^2]


class Controller(Protocol):
    """A control law: plain Python, no ROS. The in-process engine and the node both call it."""

    controller_type: str

    def reset(self) -> None: ...

    def step(self, stamp_ns: int, position: Pair, reference: ReferenceSample) -> ControlOutput:
        """Answer the state measured at ``stamp_ns`` with reference ``reference``."""
        ...

    def nn_weights(self) -> list[float]:
        """W_hat flattened row-major; empty for laws without a network."""
        ...
