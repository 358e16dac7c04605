"""The in-process lockstep engine: plant, reference and controller stepped in one loop.

It uses the very objects the ROS nodes use (ArmPlant, the controllers, the references)
and the same stamps (integer nanoseconds, t = stamp * 1e-9), so a graph run with the
same configuration gives the same samples.

Sample k is the state at t_k = k dt, the reference at t_k and the command answering
it; the plant then integrates over [t_k, t_k+1] with that command held.
"""

from __future__ import annotations

import dataclasses
import time as _time
from array import array
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from arm_controller.controllers import make_controller
from arm_controller.controllers.config import ControllerConfig
from arm_controller.errors import ArmControllerError
from arm_controller.result import RunResult
from arm_controller.trajectories import make_reference
from arm_sim.plant import ArmPlant, PlantConfig, SimulationDiverged

FloatArray = npt.NDArray[np.float64]
ProgressCallback = Callable[[int, int], None]  # (steps done, steps total)

# The layout of one engine row: (q1, q2) first, then the true velocity from the state; the terms follow.
_ROW = (
    "position", "true_velocity", "velocity", "reference_position", "reference_velocity",
    "reference_acceleration", "effort", "applied_effort",
)


class RunFailed(ArmControllerError, RuntimeError):
    """A run stopped early (non-finite state); the message names the time and controller."""


def sample_times(steps: int, dt_ns: int) -> FloatArray:
    """t_k = k dt [s] of ``steps`` samples, from the integer stamps (as the graph stamps them)."""
    return (np.arange(steps, dtype=np.int64) * dt_ns * 1e-9).astype(np.float64)


def start_on_reference(plant: PlantConfig, trajectory: str) -> PlantConfig:
    """The plant config with q(0) = qd(0), q'(0) = qd'(0) (docs/paper-conventions.md)."""
    ref = make_reference(trajectory).sample(0.0)
    return dataclasses.replace(plant, initial_position=ref.position, initial_velocity=ref.velocity)


def run_inprocess(
    plant_config: PlantConfig,
    controller_config: ControllerConfig,
    progress: ProgressCallback | None = None,
    record_weights: bool = True,
) -> RunResult:
    """Run ``plant_config.duration`` seconds in lockstep and return every sample."""
    plant = ArmPlant(start_on_reference(plant_config, controller_config.trajectory))
    controller = make_controller(controller_config)
    reference = make_reference(controller_config.trajectory)
    steps, dt_ns = plant_config.steps, plant_config.dt_ns
    norm_of = controller.weight_norm if record_weights and controller.weights() else None
    row = (*_ROW, *controller.term_names)

    # One flat row of doubles per step, in SIGNALS order (2 per signal): the tuples made
    # by the step die at once, and the arrays are a view of the buffer after the loop.
    rows = array("d")
    norms = array("d")
    chunk = max(1, steps // 100)
    sample, step_law, step_plant, extend = reference.sample, controller.step, plant.step, rows.extend
    started = _time.perf_counter()
    state = plant.state
    for k in range(steps):
        stamp = k * dt_ns
        ref = sample(stamp * 1e-9)
        out = step_law(stamp, (state[0], state[1]), ref)
        applied = plant.applied  # V that brought the arm to this state (JointState.effort)
        try:
            next_state = step_plant(out.effort)
        except SimulationDiverged:
            raise RunFailed(
                f"{controller_config.controller_type} on {controller_config.trajectory}: "
                f"the plant state became non-finite at t = {(k + 1) * plant.dt:.4f} s"
            ) from None
        p, v, a = ref
        extend((*state, *out.velocity, *p, *v, *a, *out.effort, *applied, *out.terms))
        if norm_of is not None:
            norms.append(norm_of())
        state = next_state
        if progress is not None and k % chunk == 0:
            progress(k, steps)
    wall = _time.perf_counter() - started
    if progress is not None:
        progress(steps, steps)
    table = np.frombuffer(rows, dtype=float).reshape(steps, 2 * len(row)).copy()
    signals = {name: table[:, 2 * i:2 * i + 2] for i, name in enumerate(row)}
    return RunResult(
        controller=controller_config.controller_type,
        trajectory=controller_config.trajectory,
        seed=plant_config.seed,
        dt=plant_config.dt,
        time=sample_times(steps, dt_ns),
        signals=signals,
        nn_weight_norm=np.frombuffer(norms, dtype=float).copy() if norms else np.zeros(steps),
        wall_s=wall,
        records_weights=norm_of is not None,
    )
