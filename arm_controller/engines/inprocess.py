"""The in-process lockstep engine: plant, reference and controller stepped in one loop.

It uses the very objects the ROS nodes use (ArmPlant, the controllers, the references)
and the same stamps (integer nanoseconds, t = stamp * 1e-9), so a graph run with the
same configuration gives the same samples.

Sample k is the state at t_k = k dt, the reference at t_k and the command answering
it; the plant then integrates over [t_k, t_k+1] with that command held.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time as _time
import traceback
from array import array
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt

from arm_controller.controllers import make_controller
from arm_controller.controllers.base import law_failure, law_raised, output_problem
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
    """A run stopped early (non-finite state, a law that raised or broke its contract); the
    message names the time and controller."""


def run_label(controller_type: str, trajectory: str, seed: int) -> str:
    """``pid on periodic, seed 0``: how a failed run is named on every engine."""
    return f"{controller_type} on {trajectory}, seed {seed}"


def log_traceback(exc: BaseException, name: str, directory: Path | None = None) -> Path:
    """Write ``exc``'s traceback to a new file ``<name>-<n>.traceback.log`` in ``directory``
    (created if missing; default: the system's temporary directory); its path."""
    where = directory if directory is not None else Path(tempfile.gettempdir())
    where.mkdir(parents=True, exist_ok=True)
    fd, path = tempfile.mkstemp(prefix=f"{name}-", suffix=".traceback.log", dir=where)
    with os.fdopen(fd, "w") as out:
        out.write("".join(traceback.format_exception(exc)))
    return Path(path)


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
    log_dir: Path | None = None,
) -> RunResult:
    """Run ``plant_config.duration`` seconds in lockstep and return every sample.

    Raises :class:`RunFailed` when the plant state becomes non-finite, or when the law's
    step raises (its traceback written to a file in ``log_dir``, default the temporary
    directory, that the message names) or returns what
    :func:`~arm_controller.controllers.base.output_problem` refuses."""
    plant = ArmPlant(start_on_reference(plant_config, controller_config.trajectory))
    controller = make_controller(controller_config)
    reference = make_reference(controller_config.trajectory)
    steps, dt_ns = plant_config.steps, plant_config.dt_ns
    norm_of = controller.weight_norm if record_weights and controller.weights() else None
    row = (*_ROW, *controller.term_names)
    ctype = controller_config.controller_type
    label = run_label(ctype, controller_config.trajectory, plant_config.seed)
    term_count = 2 * len(controller.term_names)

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
        try:
            out = step_law(stamp, (state[0], state[1]), ref)
        except Exception as exc:  # third-party code: one line naming the run, the traceback in a file
            where = log_traceback(exc, f"{ctype}-{controller_config.trajectory}-seed{plant_config.seed}", log_dir)
            raise RunFailed(f"{label}: {law_raised(ctype, stamp, exc)} (traceback in {where})") from None
        problem = output_problem(out, term_count)
        if problem is not None:
            raise RunFailed(f"{label}: {law_failure(ctype, stamp, problem)}")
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
