"""Writing small run bags for the offline-analysis tests, without ROS (rosbags Writer, MCAP).

Each bag carries a run status like the recorder's (default ``complete``, every planned
step recorded); ``status=None`` writes a bag as it was before run statuses, a name
writes that status at the last step, a RunStatus writes it as given.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from arm_controller.bags.write import RunBagWriter
from arm_controller.controllers.base import PAPER_TERMS, ControlOutput
from arm_controller.result import COMPLETE, SIGNALS, RunResult, RunStatus
from arm_controller.trajectories import ReferenceSample

NAMES = ("joint1", "joint2")
Pair = tuple[float, float]


def _pair(a: np.ndarray, k: int) -> tuple[float, ...]:
    """Row k of a signal: one value per joint."""
    return tuple(float(x) for x in a[k])


StatusArg = RunStatus | str | None


def make_status(status: StatusArg, n: int, dt: float, controller: str, trajectory: str = "", seed: int = -1,
                planned: int | None = None) -> RunStatus | None:
    """The RunStatus a test bag of ``n`` steps carries (see the module docstring)."""
    if status is None or isinstance(status, RunStatus):
        return status
    planned = n if planned is None else planned
    return RunStatus(status, round((n - 1) * dt, 9), planned, n, controller=controller, trajectory=trajectory,
                     seed=seed, duration_s=round(planned * dt, 9))


def write_result_bag(path: Path, result: RunResult, status: StatusArg = COMPLETE,
                     planned: int | None = None) -> Path:
    """A bag with the three lockstep topics of an in-process run, as the graph records them."""
    dt_ns = round(result.dt * 1e9)
    s = result.signals
    terms = tuple(n for n in s if n not in SIGNALS)  # the law's terms, in the order it reports them
    joints = s["position"].shape[1]
    names = NAMES if joints == 2 else tuple(f"joint{j + 1}" for j in range(joints))
    with RunBagWriter(path) as w:
        run_status = make_status(status, result.steps, result.dt, result.controller, result.trajectory,
                                 result.seed, planned)
        if run_status is not None:
            w.set_status(run_status)
        for k in range(result.steps):
            stamp = k * dt_ns
            q = _pair(s["position"], k)
            w.write_joint_state(stamp, names, q, _pair(s["true_velocity"], k), _pair(s["applied_effort"], k))
            out = ControlOutput(_pair(s["effort"], k), result.dt if k else 0.0, _pair(s["velocity"], k),
                                tuple(x for n in terms for x in _pair(s[n], k)))
            ref = ReferenceSample(_pair(s["reference_position"], k), _pair(s["reference_velocity"], k),
                                  _pair(s["reference_acceleration"], k))
            w.write_command(stamp, names, out.effort)
            # Only the norm of the weights is in a RunResult: one weight of that size has it
            # (none if the law recorded none, as the controller node writes it).
            weights = [float(result.nn_weight_norm[k])] if result.records_weights else []
            w.write_controller_state(stamp, controller_type=result.controller, step=k, names=names, position=q,
                                     reference=ref, out=out, term_names=terms, nn_weights=weights)
    return path


def write_synthetic_bag(
    path: Path, n: int, dt: float, *, reference: Callable[[float], ReferenceSample],
    position_error: Callable[[float], Pair], velocity: Pair, controller: str = "nftsmc",
    status: StatusArg = COMPLETE, planned: int | None = None,
) -> Path:
    """ControllerState messages with q = qd + position_error(t) and a constant measured
    velocity; the reference velocity is recorded as it is given."""
    dt_ns = round(dt * 1e9)
    zero = (0.0, 0.0)
    with RunBagWriter(path) as w:
        run_status = make_status(status, n, dt, controller, planned=planned)
        if run_status is not None:
            w.set_status(run_status)
        for k in range(n):
            stamp = k * dt_ns
            t = stamp * 1e-9
            ref = reference(t)
            e = position_error(t)
            q = (ref.position[0] + e[0], ref.position[1] + e[1])
            out = ControlOutput(zero, dt if k else 0.0, velocity, (0.0,) * (2 * len(PAPER_TERMS)))
            w.write_joint_state(stamp, NAMES, q, velocity, zero)
            w.write_command(stamp, NAMES, zero)
            w.write_controller_state(stamp, controller_type=controller, step=k, names=NAMES, position=q,
                                     reference=ref, out=out, term_names=PAPER_TERMS)
    return path
