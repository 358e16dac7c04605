"""The batch engine: many runs in one compiled, parallel loop (:mod:`arm_controller.engines.kernels`).

Each run (a plant config and a controller config, as for the in-process engine) is
packed into rows of numbers; runs of equal length go through
:func:`~arm_controller.engines.kernels.simulate` together, on all cores, in chunks of at
most ``chunk`` runs (what one chunk holds: budget.BATCH_BYTES_PER_STEP per step and run). The disturbance
of each (bound, seed) is drawn once per chunk by :class:`arm_sim.disturbance.UniformDisturbance`,
the generator the plant uses.

Results equal the in-process engine's bit for bit: every sample and the NN weight norm,
hence every RMSE and every study metric (``test/unit/engines/test_batch.py``). A run whose
plant state becomes non-finite fails with the in-process engine's message.

A law takes part when its plugin names a kernel (``ControllerPlugin.kernel``, one of
:data:`KERNELS`) and its trajectory is one of :data:`TRAJECTORIES`; :func:`unsupported`
says why another does not (the callers run it in process).
"""

from __future__ import annotations

import contextlib
import time as _time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from arm_controller.analysis.metrics import Scores, filter_coefficients, rmse, sample_spacing
from arm_controller.controllers import registry
from arm_controller.controllers.blocks.rbf import RadialBasisNetwork, grid_centres
from arm_controller.controllers.blocks.tde import TimeDelayEstimator
from arm_controller.controllers.config import (
    ControllerConfig,
    NFTSMCTDEConfig,
    PIDConfig,
    ProposedConfig,
    SlidingModeConfig,
)
from arm_controller.engines import budget
from arm_controller.engines import kernels as K  # noqa: N812 - the kernel's layout names read as K.I_*, K.F_*
from arm_controller.engines.inprocess import _ROW, sample_times, start_on_reference
from arm_controller.result import RunResult
from arm_controller.trajectories import AperiodicReference, PickAndPlaceReference
from arm_sim.disturbance import UniformDisturbance
from arm_sim.dynamics import ScaledModel
from arm_sim.plant import PlantConfig

TRAJECTORIES = {"periodic": K.TRAJ_PERIODIC, "aperiodic": K.TRAJ_APERIODIC, "pick_and_place": K.TRAJ_PICK}


@dataclass(frozen=True)
class Job:
    """One run for the batch engine: what ``run_inprocess`` takes."""

    plant: PlantConfig
    controller: ControllerConfig


@dataclass
class Outcome:
    """What the batch engine gives back for one run.

    ``scores`` (None when the run failed, ``error`` then says why and when), the per-sample
    position error, command and NN weight norm when asked for (``arrays``), the whole
    :class:`RunResult` when asked for (``record``). ``wall_s`` is the chunk's wall time
    times the threads, shared out over its runs (core-seconds per run).
    """

    job: Job
    steps: int
    scores: Scores | None
    wall_s: float
    error: str | None = None
    time: np.ndarray | None = None
    position_error: np.ndarray | None = None
    effort: np.ndarray | None = None
    nn_weight_norm: np.ndarray | None = None
    records_weights: bool = False
    result: RunResult | None = None


def _model(model: ScaledModel) -> tuple[float, float, float, float, float]:
    return model.a, model.b, model.d, model.g1, model.g2


def _pack_pid(config: ControllerConfig, ip: np.ndarray, fp: np.ndarray) -> list[tuple[float, float]]:
    if not isinstance(config, PIDConfig):
        raise TypeError(type(config).__name__)
    ip[K.I_LAW] = K.LAW_PID
    fp[K.F_KP:K.F_KP + 2], fp[K.F_KI:K.F_KI + 2], fp[K.F_KD:K.F_KD + 2] = config.kp, config.ki, config.kd
    return []


def _pack_sliding(config: ControllerConfig, ip: np.ndarray, fp: np.ndarray) -> list[tuple[float, float]]:
    if not isinstance(config, SlidingModeConfig):
        raise TypeError(type(config).__name__)
    ip[K.I_LAW] = K.LAW_SLIDING
    fp[K.F_LAW_MODEL:K.F_LAW_MODEL + 5] = _model(config.scaled(1.0))
    fp[K.F_C1:K.F_C1 + 2], fp[K.F_C2:K.F_C2 + 2] = config.c1, config.c2
    fp[K.F_ALPHA], fp[K.F_RATIO] = config.alpha, config.ratio
    fp[K.F_GAIN:K.F_GAIN + 2] = config.switching_gain()
    ip[K.I_SATURATION] = config.switching == "saturation"
    fp[K.F_INV_LAYER] = 1.0 / config.boundary_layer
    if isinstance(config, NFTSMCTDEConfig):
        TimeDelayEstimator(config.tde_delay, config.tde_alignment)  # the same checks as the law
        ip[K.I_TDE], ip[K.I_TDE_DELAY] = 1, config.tde_delay
        ip[K.I_TDE_CENTRAL] = config.tde_alignment == "central"
    nodes: list[tuple[float, float]] = []
    if isinstance(config, ProposedConfig):
        fp[K.F_VARPI:K.F_VARPI + 2] = config.varpi
        ip[K.I_NN_STATE] = config.nn_inputs == "state"
        if config.enable_nn:
            network = RadialBasisNetwork(grid_centres(config.nn_centres, 4), config.nn_width,
                                         config.nn_learning_rate, config.nn_leakage)
            if network.diagonal is None:  # grid centres are always on the diagonal
                raise TypeError("centres off the diagonal")
            ip[K.I_NN], ip[K.I_NN_NODES] = 1, network.nodes
            fp[K.F_NN_LEARNING_RATE], fp[K.F_NN_LEAKAGE] = network.learning_rate, network.leakage
            nodes = [*network.diagonal, (network.scale, 0.0)]
    return nodes


# Compiled laws a plugin may name (ControllerPlugin.kernel): each packs a config's fields.
Packer = Callable[[ControllerConfig, np.ndarray, np.ndarray], list[tuple[float, float]]]
KERNELS: dict[str, Packer] = {"pid": _pack_pid, "sliding_mode": _pack_sliding}


def unsupported(controller: ControllerConfig) -> str | None:
    """Why the batch engine cannot compute this run (None: it can)."""
    plugin = registry.get(controller.controller_type)
    if plugin.kernel is None:
        return f"{plugin.name} has no compiled kernel"
    packer = KERNELS.get(plugin.kernel)
    if packer is None:
        return f"{plugin.name} names kernel {plugin.kernel!r}, which is not one of {', '.join(KERNELS)}"
    if controller.trajectory not in TRAJECTORIES:
        return f"trajectory {controller.trajectory!r} has no compiled kernel"
    try:
        packer(controller, np.zeros(K.N_INT, dtype=np.int64), np.zeros(K.N_FLOAT))
    except TypeError:
        return f"{plugin.name}'s config {type(controller).__name__} does not fit kernel {plugin.kernel!r}"
    return None


def _pack(job: Job, noise_row: int) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """The integer and float rows and the NN node table of one run."""
    ip = np.zeros(K.N_INT, dtype=np.int64)
    fp = np.zeros(K.N_FLOAT)
    plant = start_on_reference(job.plant, job.controller.trajectory)
    c = plant
    ip[K.I_DT_NS], ip[K.I_NOISE], ip[K.I_TDE_DELAY] = c.dt_ns, noise_row, 1
    ip[K.I_TRAJECTORY] = TRAJECTORIES[job.controller.trajectory]
    ip[K.I_REFERENCE_GUESS] = job.controller.initial_velocity == "reference"
    fp[K.F_DT] = c.dt
    fp[K.F_PLANT_MODEL:K.F_PLANT_MODEL + 5] = _model(c.scaled(1.0 + c.model_error if c.enable_model_error else 1.0))
    fp[K.F_VISCOUS] = c.viscous_friction if c.enable_friction else 0.0
    fp[K.F_COULOMB] = c.coulomb_friction if c.enable_friction else 0.0
    fp[K.F_HALF_WIDTH] = 0.5 * (c.backlash_width if c.enable_backlash else 0.0)
    if c.enable_payload and c.payload_mode == "switched":
        ip[K.I_PAYLOAD] = K.PAYLOAD_SWITCHED
        fp[K.F_SWITCHED_TORQUE:K.F_SWITCHED_TORQUE + 2] = (c.payload_scale * c.payload_torque[0],
                                                          c.payload_scale * c.payload_torque[1])
        fp[K.F_GRASP], fp[K.F_RELEASE] = c.payload_grasp, c.payload_release
    elif c.enable_payload:
        ip[K.I_PAYLOAD] = K.PAYLOAD_SINUSOIDAL
        fp[K.F_PAYLOAD_A:K.F_PAYLOAD_A + 2] = (c.payload_scale * c.payload_amplitude[0],
                                              c.payload_scale * c.payload_amplitude[1])
        fp[K.F_PAYLOAD_FREQUENCY] = c.payload_frequency
    fp[K.F_INITIAL:K.F_INITIAL + 4] = (*c.initial_position, *c.initial_velocity)
    fp[K.F_APERIODIC_A:K.F_APERIODIC_A + 2] = AperiodicReference.amplitude
    pick = PickAndPlaceReference
    fp[K.F_PICK:K.F_PICK + 2], fp[K.F_PLACE:K.F_PLACE + 2] = pick.pick, pick.place
    fp[K.F_CARRY:K.F_CARRY + 2], fp[K.F_BACK:K.F_BACK + 2] = pick.carry, pick.back
    fp[K.F_FILTER_GAIN], fp[K.F_FILTER_KEEP] = filter_coefficients(sample_spacing(sample_times(2, c.dt_ns)))
    plugin = registry.get(job.controller.controller_type)
    if plugin.kernel is None or plugin.kernel not in KERNELS:
        raise ValueError(f"{plugin.name}: no compiled kernel (check batch.unsupported first)")
    nodes = KERNELS[plugin.kernel](job.controller, ip, fp)
    return ip, fp, nodes


def _failure(job: Job, step: int) -> str:
    # run_inprocess's RunFailed message.
    return (f"{job.controller.controller_type} on {job.controller.trajectory}: "
            f"the plant state became non-finite at t = {(step + 1) * job.plant.dt:.4f} s")


def _chunk(jobs: Sequence[Job], record: bool, arrays: bool, threads: int) -> list[Outcome]:
    steps = jobs[0].plant.steps
    sources: dict[tuple[tuple[float, float], int], int] = {}
    packed = []
    for job in jobs:
        p = job.plant
        key = (p.disturbance_bound if p.enable_disturbance else (0.0, 0.0), p.seed)
        packed.append(_pack(job, sources.setdefault(key, len(sources))))
    noise = np.empty((len(sources), steps, 2))
    for (bound, seed), row in sources.items():
        noise[row] = UniformDisturbance(bound, seed).draw(steps)
    runs = len(jobs)
    width = max(len(n) for _, _, n in packed) or 1
    ip = np.stack([p[0] for p in packed])
    fp = np.stack([p[1] for p in packed])
    nn = np.zeros((runs, width, 2))
    for r, (_, _, nodes) in enumerate(packed):
        if nodes:
            nn[r, :len(nodes)] = nodes
    pos_err = np.empty((runs, steps, 2))
    vel_err = np.empty((runs, steps, 2))
    effort = np.empty((runs, steps, 2))
    wnorm = np.empty((runs, steps))
    record_rows = np.empty((runs, steps if record else 0, K.RECORD_WIDTH))
    failed = np.empty(runs, dtype=np.int64)
    started = _time.perf_counter()
    K.simulate(ip, fp, nn, noise, steps, pos_err, vel_err, effort, wnorm, record_rows, failed)
    wall = (_time.perf_counter() - started) * threads / runs
    time = sample_times(steps, jobs[0].plant.dt_ns)
    out = []
    for r, job in enumerate(jobs):
        with_nn = bool(ip[r, K.I_NN])
        if failed[r] >= 0:
            out.append(Outcome(job, int(failed[r]), None, wall, error=_failure(job, int(failed[r]))))
            continue
        pe, ve = rmse(pos_err[r]), rmse(vel_err[r])  # metrics.score's RMSE of the same arrays
        outcome = Outcome(job, steps, Scores((pe[0], pe[1]), (ve[0], ve[1])), wall, records_weights=with_nn)
        if arrays:
            outcome.time, outcome.position_error, outcome.effort = time, pos_err[r], effort[r]
            outcome.nn_weight_norm = wnorm[r] if with_nn else np.zeros(steps)
        if record:
            names = (*_ROW, *registry.get(job.controller.controller_type).term_names)
            rows = record_rows[r]
            outcome.result = RunResult(
                controller=job.controller.controller_type, trajectory=job.controller.trajectory,
                seed=job.plant.seed, dt=job.plant.dt, time=time,
                signals={name: rows[:, 2 * i:2 * i + 2] for i, name in enumerate(names)},
                nn_weight_norm=wnorm[r].copy() if with_nn else np.zeros(steps), wall_s=wall, engine="batch",
                records_weights=with_nn)
        out.append(outcome)
    return out


def threads() -> int:
    """Threads the parallel loop uses (numba's, by default the CPU count)."""
    return int(numba.get_num_threads())


@contextlib.contextmanager
def limited_threads(n: int) -> Iterator[int]:
    """Within the block the parallel loop uses ``n`` threads (at most numba's maximum); yields the number."""
    previous = numba.get_num_threads()
    count = max(1, min(n, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    numba.set_num_threads(count)
    try:
        yield count
    finally:
        numba.set_num_threads(previous)


def run_batch(jobs: Sequence[Job], *, record: bool = False, arrays: bool = False,
              chunk: int = budget.BATCH_CHUNK) -> Iterator[Outcome]:
    """Run ``jobs`` (each supported: :func:`unsupported` is None) and yield their outcomes in order.

    Consecutive jobs of equal length run as one chunk of at most ``chunk`` runs; with
    ``record`` every outcome carries the whole :class:`RunResult`, with ``arrays`` the
    position error, command and weight norm per sample (each costs memory per step).
    """
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    for job in jobs:
        reason = unsupported(job.controller)
        if reason is not None:
            raise ValueError(f"batch engine: {reason}")
    n = threads()
    start = 0
    while start < len(jobs):
        steps = jobs[start].plant.steps
        end = start + 1
        while end < len(jobs) and end - start < chunk and jobs[end].plant.steps == steps:
            end += 1
        yield from _chunk(jobs[start:end], record, arrays, n)
        start = end
