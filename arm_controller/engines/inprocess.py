"""The in-process lockstep engine: plant, reference and controller stepped in one loop.

It uses the very objects the ROS nodes use (ArmPlant, the controllers, the references)
and the same stamps (integer nanoseconds, t = stamp * 1e-9), so a graph run with the
same configuration gives the same samples.

Sample k is the state at t_k = k dt, the reference at t_k and the command answering
it; the plant then integrates over [t_k, t_k+1] with that command held.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import tempfile
import time as _time
import traceback
from array import array
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import numpy.typing as npt

from arm_controller.controllers import Controller, make_controller
from arm_controller.controllers.base import (
    CompiledController,
    ControlOutput,
    law_failure,
    law_raised,
    output_problem,
)
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines import loop
from arm_controller.errors import ArmControllerError
from arm_controller.result import SIGNALS, RunResult
from arm_controller.trajectories import ReferenceSample, make_reference
from arm_sim.jit import cache_dir, jit
from arm_sim.params import ConfigError
from arm_sim.plant import ArmPlant, PlantConfig, SimulationDiverged

FloatArray = npt.NDArray[np.float64]
ProgressCallback = Callable[[int, int], None]  # (steps done, steps total)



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


@jit
def record_sample(row: FloatArray, x: FloatArray, reference: FloatArray, out: FloatArray, applied: FloatArray) -> bool:
    """One table row (signals x joints) in SIGNALS order, then the terms, from the plant state ``x``
    (q, q'), the reference rows, the law's ``out`` rows (effort, velocity, terms) and V.

    Returns whether the effort and the velocity are finite (the check of ``output_problem``)."""
    n = row.shape[1]
    finite = True
    for j in range(n):
        row[0, j] = x[j]
        row[1, j] = out[1, j]
        row[2, j] = x[n + j]
        row[3, j] = reference[0, j]
        row[4, j] = reference[1, j]
        row[5, j] = reference[2, j]
        row[6, j] = out[0, j]
        row[7, j] = applied[j]
        finite = finite and math.isfinite(out[0, j]) and math.isfinite(out[1, j])
    for i in range(out.shape[0] - 2):
        for j in range(n):
            row[8 + i, j] = out[2 + i, j]
    return finite


class LawOutputProblem(Exception):
    """What :func:`~arm_controller.controllers.base.output_problem` found in a step's output."""


def array_step(controller: Controller) -> Callable[[int, FloatArray, FloatArray], FloatArray]:
    """``controller.advance`` (stamp, q, reference rows -> out rows), or the same through its ``step``
    (whose output is checked: :class:`LawOutputProblem`)."""
    advance: Callable[[int, FloatArray, FloatArray], FloatArray] | None = getattr(controller, "advance", None)
    if advance is not None and getattr(type(controller), "step", None) is CompiledController.step:
        return advance  # a subclass that overrides step is called through its step

    rows: list[FloatArray] = []

    def through_step(stamp_ns: int, q: FloatArray, reference: FloatArray) -> FloatArray:
        p, v, a = (tuple(r) for r in reference.tolist())
        o = controller.step(stamp_ns, tuple(q.tolist()), ReferenceSample(p, v, a))  # type: ignore[arg-type]
        n = q.shape[0]
        problem = output_problem(o, n * len(controller.term_names), n)
        if problem is not None:
            raise LawOutputProblem(problem)
        if not rows:
            rows.append(np.zeros((2 + len(o.terms) // n, n)))
        out = rows[0]
        out[0], out[1], out[2:] = o.effort, o.velocity, np.reshape(o.terms, (-1, n))
        return out

    return through_step


def reference_table(trajectory: str, steps: int, dt_ns: int, joints: int = 2) -> FloatArray:
    """qd, qd', qd'' of ``steps`` samples (steps x 3 x joints), from the registered reference at the stamps."""
    reference = make_reference(trajectory, joints)
    table = getattr(reference, "table", None)
    if table is not None:  # every sample at once (docs: arm_controller.trajectories)
        values = np.asarray(table(steps, dt_ns), dtype=float)
        if values.shape != (steps, 3, joints):
            raise ValueError(f"reference {trajectory!r}: its table is {values.shape}, not (steps, 3, joints) = "
                             f"{(steps, 3, joints)}")
        return values
    sample = reference.sample
    samples = [sample(k * dt_ns * 1e-9) for k in range(steps)]
    # One flat pass over the floats (np.array of nested tuples takes longer than the sampling itself).
    flat = itertools.chain.from_iterable
    values = np.fromiter(flat(flat(samples)), dtype=float)
    first = samples[0] if samples else ((0.0,) * joints,) * 3
    if len(first) != 3 or any(len(x) != joints for x in first) or values.size != steps * 3 * joints:
        raise ValueError(f"reference {trajectory!r}: its samples are not (qd, qd', qd'') of {joints} joints each")
    return values.reshape(steps, 3, joints)


def start_on_reference(plant: PlantConfig, trajectory: str) -> PlantConfig:
    """The plant config with q(0) = qd(0), q'(0) = qd'(0) (docs/paper-conventions.md), for the plant's joints."""
    ref = make_reference(trajectory, plant.joints).sample(0.0)
    return dataclasses.replace(plant, initial_position=ref.position, initial_velocity=ref.velocity)


def check_joints(plant: PlantConfig, controller: ControllerConfig) -> int:
    """The number of joints, the plant's; a ConfigError when the law's config names another number."""
    joints = plant.joints
    if controller.joints != joints:
        raise ConfigError("joint_names", f"got {controller.joints} names {list(controller.joint_names)!r} for "
                                         f"{controller.controller_type}; the plant's arm has {joints} joints")
    return joints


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
    joints = check_joints(plant_config, controller_config)
    plant = ArmPlant(start_on_reference(plant_config, controller_config.trajectory))
    controller = make_controller(controller_config)
    steps, dt_ns = plant_config.steps, plant_config.dt_ns
    norm_of = controller.weight_norm if record_weights and controller.weights() else None
    row = (*SIGNALS, *controller.term_names)
    ctype = controller_config.controller_type
    label = run_label(ctype, controller_config.trajectory, plant_config.seed)

    compiled = _compiled_run(plant, controller, controller_config, record_weights, progress)
    if compiled is not None:
        return compiled

    # The law on arrays (its compiled step, or its Python step through an adapter), the
    # reference as the registered one's samples, one table row per step in SIGNALS order.
    advance = array_step(controller)
    norms = array("d")
    chunk = max(1, steps // 100)
    step_plant, x, applied = plant.step, plant.x, plant.backlash.output
    q = x[:joints]  # a view: the plant updates x in place
    started = _time.perf_counter()
    refs = reference_table(controller_config.trajectory, steps, dt_ns, joints)
    table = np.empty((steps, len(row), joints))
    for k in range(steps):
        ref, stamp = refs[k], k * dt_ns
        try:
            out = advance(stamp, q, ref)
        except LawOutputProblem as refused:
            raise RunFailed(f"{label}: {law_failure(ctype, stamp, str(refused))}") from None
        except Exception as exc:  # third-party code: one line naming the run, the traceback in a file
            where = log_traceback(exc, f"{ctype}-{controller_config.trajectory}-seed{plant_config.seed}", log_dir)
            raise RunFailed(f"{label}: {law_raised(ctype, stamp, exc)} (traceback in {where})") from None
        # applied: V that brought the arm here (JointState.effort)
        if not record_sample(table[k], x, ref, out, applied):
            found = ControlOutput(tuple(out[0].tolist()), 0.0, tuple(out[1].tolist()), tuple(out[2:].ravel().tolist()))
            found_problem = output_problem(found, joints * len(controller.term_names), joints)
            raise RunFailed(f"{label}: {law_failure(ctype, stamp, str(found_problem))}")
        try:
            step_plant(out[0])
        except SimulationDiverged:
            raise RunFailed(
                f"{controller_config.controller_type} on {controller_config.trajectory}: "
                f"the plant state became non-finite at t = {(k + 1) * plant.dt:.4f} s"
            ) from None
        if norm_of is not None:
            norms.append(norm_of())
        if progress is not None and k % chunk == 0:
            progress(k, steps)
    wall = _time.perf_counter() - started
    if progress is not None:
        progress(steps, steps)
    signals = {name: table[:, i, :] for i, name in enumerate(row)}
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


def _compiled_run(plant: ArmPlant, controller: Controller, config: ControllerConfig, record_weights: bool,
                  progress: ProgressCallback | None) -> RunResult | None:
    """:func:`run_inprocess` in the law's compiled loop (:func:`arm_controller.engines.loop.module`'s
    ``run_span``: the same law step, record and plant functions, called in compiled code, about
    one call per percent of the run), or None when the law cannot run there (a Python law, a
    wrapper whose step is its own, ``NUMBA_DISABLE_JIT``, a kernel numba does not compile)."""
    disabled = bool(numba.config.DISABLE_JIT)  # type: ignore[attr-defined]
    if disabled or not isinstance(controller, CompiledController) or not controller.compiled_loop():
        return None
    found = loop.module(controller.kernel, cache_dir() / "loops")
    if found is None:
        return None
    c = plant.config
    joints, steps, dt_ns = plant.joints, c.steps, c.dt_ns
    ctype, trajectory = config.controller_type, config.trajectory
    label = run_label(ctype, trajectory, c.seed)
    row = (*SIGNALS, *controller.term_names)
    weighted = record_weights and bool(controller.weights())
    chunk = max(1, steps // 100)
    started = _time.perf_counter()
    refs = reference_table(trajectory, steps, dt_ns, joints)
    noise = plant.disturbance.draw(steps)
    table = np.empty((steps, len(row), joints))
    scratch = np.empty((3, steps, joints))  # position error, filtered velocity error, effort (unused here)
    wnorm = np.zeros(steps)
    x, applied, out = plant.x, plant.backlash.output, controller.out
    q, y, failure = np.zeros(joints), np.zeros(joints), np.zeros(1, dtype=np.int64)
    # Progress after steps 0, chunk, 2 chunk, ... as the Python loop reports it.
    ends = sorted({*range(1, steps + 1, chunk), steps})
    first = 0
    for end in ends:
        try:
            k = found.run_span(plant.parameters, x, applied, controller.params, controller.state, out, q, y, refs,
                               noise, first, end, dt_ns, 0.0, 1.0, scratch[0], scratch[1], scratch[2], wnorm, table,
                               True, failure)
        except numba.core.errors.NumbaError:
            if first == 0:  # numba cannot compile this kernel: nothing ran, the Python loop runs it
                plant.disturbance.reset()  # from its first sample again (drawn above)
                return None
            raise
        if k >= 0 and failure[0] == 1:
            stamp = k * dt_ns
            found_output = ControlOutput(tuple(out[0].tolist()), 0.0, tuple(out[1].tolist()),
                                         tuple(out[2:].ravel().tolist()))
            problem = output_problem(found_output, joints * len(controller.term_names), joints)
            raise RunFailed(f"{label}: {law_failure(ctype, stamp, str(problem))}")
        if k >= 0:
            raise RunFailed(f"{ctype} on {trajectory}: the plant state became non-finite at "
                            f"t = {(k + 1) * plant.dt:.4f} s")
        if progress is not None and end > 0 and (end - 1) % chunk == 0:
            progress(end - 1, steps)
        first = end
    wall = _time.perf_counter() - started
    if progress is not None:
        progress(steps, steps)
    return RunResult(
        controller=ctype, trajectory=trajectory, seed=c.seed, dt=c.dt, time=sample_times(steps, dt_ns),
        signals={name: table[:, i, :] for i, name in enumerate(row)},
        nn_weight_norm=wnorm.copy() if weighted else np.zeros(steps), wall_s=wall, records_weights=weighted)
