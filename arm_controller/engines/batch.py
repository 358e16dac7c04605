"""The batch engine: many runs in one compiled, parallel loop (:mod:`arm_controller.engines.loop`).

Each run (a plant config and a controller config, as for the in-process engine) is
packed into rows of numbers by the plant's and the law's own ``pack``; runs of equal
length and the same law go through the law's compiled loop together, on all cores, in
chunks of at most ``chunk`` runs (what one chunk holds: budget.BATCH_BYTES_PER_STEP per
step and run). The disturbance of each (bound, seed) is drawn once per chunk by
:class:`arm_sim.disturbance.UniformDisturbance`, the generator the plant uses, and the
reference of each trajectory is sampled once by the registered reference itself.

Results equal the in-process engine's bit for bit: every sample and the NN weight norm,
hence every RMSE and every study metric (``test/unit/engines/test_batch.py``). A run whose
plant state becomes non-finite fails with the in-process engine's message.

A law takes part when its plugin carries a kernel (``ControllerPlugin.kernel``) that
numba compiles; :func:`unsupported` says why another does not (the callers run it in
process).

The loop runs in a worker thread (compiled with ``nogil``) while the caller's thread
polls it every :data:`POLL_S`: ``progress`` gets (runs done, steps done) of the whole
call, and a signal (Ctrl-C) stops every run of the chunk within milliseconds
(:data:`loop.POLL_STEPS` steps) and raises :class:`BatchInterrupted` with the runs that
completed; a stopped run never yields an outcome.
"""

from __future__ import annotations

import contextlib
import threading
import time as _time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from arm_controller.analysis.metrics import Scores, filter_coefficients, rmse, sample_spacing
from arm_controller.controllers import registry
from arm_controller.controllers.base import LawKernel
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines import budget, loop
from arm_controller.engines.inprocess import check_joints, reference_table, sample_times, start_on_reference
from arm_controller.result import SIGNALS, RunResult
from arm_controller.signals import Interrupted, signals_deferred
from arm_sim import jit
from arm_sim import plant as arm_plant
from arm_sim.disturbance import UniformDisturbance
from arm_sim.plant import PlantConfig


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


# How often the caller's thread looks at a running chunk (progress, signals) [s].
POLL_S = 0.05
# (runs done, steps done) of a whole run_batch call, from its thread.
BatchProgress = Callable[[int, int], None]


class BatchInterrupted(Interrupted):
    """A signal stopped :func:`run_batch` within a chunk.

    ``finished``: the outcomes of the chunk's runs that had completed (or diverged), in job
    order; ``stopped``: the jobs that had not, whose outcome is never given. The outcomes
    of earlier chunks were yielded before.
    """

    def __init__(self, signum: int, finished: list[Outcome], stopped: list[Job]) -> None:
        super().__init__(signum)
        self.finished = finished
        self.stopped = stopped


class _Stopped(BaseException):
    """Within the batch engine: a signal stopped a group; its complete outcomes by row."""

    def __init__(self, signum: int, complete: dict[int, Outcome]) -> None:
        super().__init__(signum)
        self.signum = signum
        self.complete = complete


_COMPILED: dict[int, tuple[LawKernel, Callable[..., None] | None, str | None]] = {}


def _simulator(kernel: LawKernel, name: str, config: ControllerConfig) -> tuple[Callable[..., None] | None, str | None]:
    """The kernel's compiled loop, or None and why not (built and tried once per process)."""
    known = _COMPILED.get(id(kernel))
    if known is not None and known[0] is kernel:
        return known[1], known[2]
    simulate: Callable[..., None] | None = None
    reason: str | None = None
    try:
        simulate = loop.simulator(kernel, jit.cache_dir() / "loops")
        if simulate is None:
            reason = f"{name}'s kernel functions are not importable by name"
        else:
            _probe(simulate, kernel, config)
    except Exception as exc:  # numba's typing or lowering errors: the law runs in process
        simulate, reason = None, f"{name}'s kernel does not compile ({type(exc).__name__})"
    _COMPILED[id(kernel)] = (kernel, simulate, reason)
    return simulate, reason


def _probe(simulate: Callable[..., None], kernel: LawKernel, config: ControllerConfig) -> None:
    """Two steps of one run (compiled now, or loaded from the cache): raises if numba cannot compile it."""
    joints, steps = len(config.joint_names), 2
    law = kernel.pack(config, joints)
    terms = len(registry.get(config.controller_type).term_names)
    simulate(arm_plant.pack(PlantConfig())[None], np.zeros((1, 2 * joints)), law[None],
             np.array([len(law)], dtype=np.int64), np.zeros((1, steps, 3, joints)), np.zeros(1, dtype=np.int64),
             np.zeros((1, steps, joints)), np.zeros(1, dtype=np.int64), steps, 100_000, 0.5, 0.5, terms,
             np.empty((1, steps, joints)), np.empty((1, steps, joints)), np.empty((1, steps, joints)),
             np.empty((1, steps)), np.empty((1, 0, len(SIGNALS) + terms, joints)), np.empty(1, dtype=np.int64),
             np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64))


def unsupported(controller: ControllerConfig) -> str | None:
    """Why the batch engine cannot compute this run (None: it can)."""
    plugin = registry.get(controller.controller_type)
    if plugin.kernel is None:
        return f"{plugin.name} has no compiled kernel"
    try:
        plugin.kernel.pack(controller, len(controller.joint_names))
    except (TypeError, AttributeError, ValueError) as exc:
        return f"{plugin.name}'s config {type(controller).__name__} does not fit its kernel ({exc})"
    return _simulator(plugin.kernel, plugin.name, controller)[1]


def _failure(job: Job, step: int) -> str:
    # run_inprocess's RunFailed message.
    return (f"{job.controller.controller_type} on {job.controller.trajectory}: "
            f"the plant state became non-finite at t = {(step + 1) * job.plant.dt:.4f} s")


class _Watch:
    """The progress of a run_batch call: steps of the chunks done, and the caller's callback."""

    def __init__(self, progress: BatchProgress | None) -> None:
        self.progress = progress
        self.runs = 0
        self.steps = 0

    def report(self, done: np.ndarray, failed: np.ndarray) -> None:
        if self.progress is not None:
            self.progress(self.runs + int(np.count_nonzero(failed != _RUNNING)), self.steps + int(done.sum()))

    def add(self, done: np.ndarray) -> None:
        self.runs += len(done)
        self.steps += int(done.sum())
        self.report(done[:0], done[:0])


_RUNNING = -3  # failed[r] before run r returns (loop.COMPLETE, loop.STOPPED or the diverged step after)


def _simulate(simulate: Callable[..., None], args: tuple[object, ...], threads: int, watch: _Watch) -> None:
    """``simulate(*args)`` in a worker thread, polled from this one; on a signal, stop it and re-raise."""
    failed, done, stop = args[-3], args[-2], args[-1]
    assert isinstance(failed, np.ndarray) and isinstance(done, np.ndarray) and isinstance(stop, np.ndarray)
    errors: list[BaseException] = []
    ended = threading.Event()

    def work() -> None:
        try:
            numba.set_num_threads(threads)  # numba's settings are per thread: the caller's (engines.loop.in_threads)
            simulate(*args)
        except BaseException as exc:  # re-raised in the caller's thread
            errors.append(exc)
        finally:
            ended.set()

    worker = threading.Thread(target=work, name="arm-batch", daemon=True)
    # Waited for on an Event, not by Thread.join: a join cut by a signal can leave the thread
    # looking finished while it runs (CPython gh-90882).
    try:
        with signals_deferred():  # started whole, so that a signal always finds it running
            worker.start()
        while not ended.wait(POLL_S):
            watch.report(done, failed)
    except BaseException:  # a signal (Interrupted, KeyboardInterrupt): every run stops within POLL_STEPS steps
        stop[0] = 1
        if worker.ident is not None:
            ended.wait()
        raise
    finally:
        if ended.is_set():
            worker.join()
    if errors:
        raise errors[0]


def _group(jobs: Sequence[Job], record: bool, arrays: bool, threads: int,
           references: dict[tuple[str, int, int, int], np.ndarray], watch: _Watch) -> list[Outcome]:
    """Runs of one law, one length and one number of joints through the law's loop."""
    steps = jobs[0].plant.steps
    plugin = registry.get(jobs[0].controller.controller_type)
    kernel = plugin.kernel
    assert kernel is not None
    simulate, reason = _simulator(kernel, plugin.name, jobs[0].controller)
    if simulate is None:
        raise ValueError(f"batch engine: {reason}")
    joints = check_joints(jobs[0].plant, jobs[0].controller)
    terms = len(plugin.term_names)
    sources: dict[tuple[tuple[float, ...], int], int] = {}
    trajectories: dict[str, int] = {}
    params, initial, laws, noise_rows, ref_rows, weighted = [], [], [], [], [], []
    dt_ns = jobs[0].plant.dt_ns
    for job in jobs:
        p = start_on_reference(job.plant, job.controller.trajectory)
        params.append(arm_plant.pack(p))
        initial.append((*p.initial_position, *p.initial_velocity))
        law = kernel.pack(job.controller, joints)
        laws.append(law)
        weighted.append(kernel.weights is not None and kernel.weights(law, kernel.initial(law)).size > 0)
        key = (p.disturbance_bound if p.enable_disturbance else (0.0,) * joints, p.seed)
        noise_rows.append(sources.setdefault(key, len(sources)))
        ref_rows.append(trajectories.setdefault(job.controller.trajectory, len(trajectories)))
    noise = np.empty((len(sources), steps, joints))
    for (bound, seed), row in sources.items():
        noise[row] = UniformDisturbance(bound, seed).draw(steps)
    refs = np.empty((len(trajectories), steps, 3, joints))
    for name, row in trajectories.items():
        key_ref = (name, steps, dt_ns, joints)
        if key_ref not in references:
            references[key_ref] = reference_table(name, steps, dt_ns, joints)
        refs[row] = references[key_ref]
    runs = len(jobs)
    lengths = np.array([len(law) for law in laws], dtype=np.int64)
    lp = np.zeros((runs, max(int(lengths.max()), 1)))
    for r, law in enumerate(laws):
        lp[r, :len(law)] = law
    pos_err = np.empty((runs, steps, joints))
    vel_err = np.empty((runs, steps, joints))
    effort = np.empty((runs, steps, joints))
    wnorm = np.empty((runs, steps))
    record_rows = np.empty((runs, steps if record else 0, len(SIGNALS) + terms, joints))
    failed = np.full(runs, _RUNNING, dtype=np.int64)
    done = np.zeros(runs, dtype=np.int64)
    gain, keep = filter_coefficients(sample_spacing(sample_times(2, dt_ns)))
    plants = np.zeros((runs, max(len(pp) for pp in params)))  # arms of one number of joints may differ in size
    for r, pp in enumerate(params):
        plants[r, :len(pp)] = pp
    started = _time.perf_counter()
    try:
        _simulate(simulate, (plants, np.array(initial, dtype=float), lp, lengths, refs,
                             np.array(ref_rows, dtype=np.int64), noise, np.array(noise_rows, dtype=np.int64), steps,
                             dt_ns, gain, keep, terms, pos_err, vel_err, effort, wnorm, record_rows, failed, done,
                             np.zeros(1, dtype=np.int64)), threads, watch)
    except Interrupted as exc:
        complete = [r for r in range(runs) if failed[r] == loop.COMPLETE or failed[r] >= 0]  # never one cut short
        finished = _outcomes(jobs, complete, failed, pos_err, vel_err, effort, wnorm, record_rows, weighted,
                             plugin.term_names, record, arrays, (_time.perf_counter() - started) * threads / runs)
        raise _Stopped(exc.signum, dict(zip(complete, finished, strict=True))) from exc
    wall = (_time.perf_counter() - started) * threads / runs
    watch.add(done)
    return _outcomes(jobs, range(runs), failed, pos_err, vel_err, effort, wnorm, record_rows, weighted,
                     plugin.term_names, record, arrays, wall)


def _outcomes(jobs: Sequence[Job], rows: Sequence[int], failed: np.ndarray, pos_err: np.ndarray,
              vel_err: np.ndarray, effort: np.ndarray, wnorm: np.ndarray, record_rows: np.ndarray,
              weighted: list[bool], term_names: tuple[str, ...], record: bool, arrays: bool,
              wall: float) -> list[Outcome]:
    """The outcomes of the runs ``rows`` of a chunk (each complete or diverged)."""
    steps, dt_ns = pos_err.shape[1], jobs[0].plant.dt_ns
    time = sample_times(steps, dt_ns)
    names = (*SIGNALS, *term_names)
    out = []
    for r in rows:
        job = jobs[r]
        with_nn = weighted[r]
        if failed[r] >= 0:
            out.append(Outcome(job, int(failed[r]), None, wall, error=_failure(job, int(failed[r]))))
            continue
        pe, ve = rmse(pos_err[r]), rmse(vel_err[r])  # metrics.score's RMSE of the same arrays
        outcome = Outcome(job, steps, Scores(pe, ve), wall, records_weights=with_nn)
        if arrays:
            outcome.time, outcome.position_error, outcome.effort = time, pos_err[r], effort[r]
            outcome.nn_weight_norm = wnorm[r] if with_nn else np.zeros(steps)
        if record:
            recorded = record_rows[r]
            outcome.result = RunResult(
                controller=job.controller.controller_type, trajectory=job.controller.trajectory,
                seed=job.plant.seed, dt=job.plant.dt, time=time,
                signals={name: recorded[:, i, :] for i, name in enumerate(names)},
                nn_weight_norm=wnorm[r].copy() if with_nn else np.zeros(steps), wall_s=wall, engine="batch",
                records_weights=with_nn)
        out.append(outcome)
    return out


def _chunk(jobs: Sequence[Job], record: bool, arrays: bool, threads: int,
           references: dict[tuple[str, int, int, int], np.ndarray], watch: _Watch) -> list[Outcome]:
    """Jobs of one length: each law's runs through its loop, outcomes in the jobs' order."""
    groups: dict[tuple[str, int], list[int]] = {}
    for i, job in enumerate(jobs):
        groups.setdefault((job.controller.controller_type, job.plant.joints), []).append(i)
    outcomes: list[Outcome | None] = [None] * len(jobs)
    for indices in groups.values():
        try:
            group = _group([jobs[i] for i in indices], record, arrays, threads, references, watch)
        except _Stopped as exc:  # the chunk's runs that completed, in the jobs' order
            for row, outcome in exc.complete.items():
                outcomes[indices[row]] = outcome
            raise BatchInterrupted(exc.signum, [o for o in outcomes if o is not None],
                                   [job for job, o in zip(jobs, outcomes, strict=True) if o is None]
                                   ) from exc.__cause__
        for i, outcome in zip(indices, group, strict=True):
            outcomes[i] = outcome
    return [o for o in outcomes if o is not None]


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
              chunk: int = budget.BATCH_CHUNK, progress: BatchProgress | None = None) -> Iterator[Outcome]:
    """Run ``jobs`` (each supported: :func:`unsupported` is None) and yield their outcomes in order.

    Consecutive jobs of equal length run as one chunk of at most ``chunk`` runs; with
    ``record`` every outcome carries the whole :class:`RunResult`, with ``arrays`` the
    position error, command and weight norm per sample (each costs memory per step).
    ``progress(runs done, steps done)`` is called every :data:`POLL_S` while a chunk runs.
    A signal (:class:`~arm_controller.signals.Interrupted`) within a chunk stops it at
    once and raises :class:`BatchInterrupted`.
    """
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    for job in jobs:
        reason = unsupported(job.controller)
        if reason is not None:
            raise ValueError(f"batch engine: {reason}")
    n = threads()
    references: dict[tuple[str, int, int, int], np.ndarray] = {}
    watch = _Watch(progress)
    start = 0
    while start < len(jobs):
        steps = jobs[start].plant.steps
        end = start + 1
        while end < len(jobs) and end - start < chunk and jobs[end].plant.steps == steps:
            end += 1
        yield from _chunk(jobs[start:end], record, arrays, n, references, watch)
        start = end
