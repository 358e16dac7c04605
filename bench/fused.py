#!/usr/bin/env python3
"""The batch kernel loop against a hand-fused bound and against an older tree's batch loop.

Issue 17's speed targets for the generic batch loop (:mod:`arm_controller.engines.loop`):
at least 0.8x a minimal hand-fused numba loop of the same plant and NFTSMC + TDE math,
and at least the steps/s per core of the tree before the compiled laws.

* **fused**: :func:`fused_simulate` below, the paper's arm (Eq. 26: true model, friction,
  sinusoidal payload, backlash Eq. 12, noise held, RK4) and NFTSMC + TDE (Eqs. 28-31,
  39-43 with L = 1 sample, central alignment, sign switching) written out in scalars, no
  arrays of state, no ring buffer, no call per block. It is the one deliberate copy of
  the math in the project: a bound for speed, built from the configs' fields alone (not
  from the packages' ``pack`` layouts), and checked on every invocation against the
  batch engine: the per-sample position error and command, and the filtered-velocity
  RMSE, must agree to ``--tolerance`` relative (they agree bit for bit when the operation
  order is the same; the report says which).
* **batch**: :func:`arm_controller.engines.batch.run_batch` on the same job, the compiled
  loop's call alone timed (packing, noise and scoring are not).
* **old** (``--old TREE``): that tree's batch engine on the same job, its compiled loop's
  call alone timed, in a process of its own (``TREE/.venv/bin/python``), once per round.

Each loop runs ``--runs`` copies of the run (10 s = 100 000 steps by default) on one
thread; a round times each loop once, the order rotating from round to round; the
medians of ``--rounds`` are printed, per wall second and per CPU second.

Usage (from the repository root)::

    python bench/fused.py [--old /path/to/old/tree] [--rounds 5] [--runs 4] [--duration 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np

if __package__ in (None, ""):  # run as a script: make `arm_controller` and `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arm_controller.analysis.metrics import filter_coefficients, rmse, sample_spacing
from arm_controller.controllers.config import NFTSMCTDEConfig
from arm_controller.engines.batch import Job, limited_threads, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import reference_table, sample_times, start_on_reference
from arm_controller.paths import config_dir
from arm_sim.disturbance import UniformDisturbance
from arm_sim.plant import PlantConfig
from bench.batch import timed_loops

LAW = "nftsmc_tde"

# What the old tree's process runs: its batch engine on the same job, the compiled loop's
# call timed (kernels.simulate before the compiled laws, the law's loop after them).
OLD_CODE = r"""
import json, sys, time
from arm_controller.engines import batch
from arm_controller.engines.batch import Job, limited_threads, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.paths import config_dir
law, duration, runs = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
plant = load_plant(config_dir(), {"duration": duration, "seed": 0})
jobs = [Job(plant, load_controller(config_dir(), law, {"trajectory": "periodic"}))] * runs
spent = []
def timing(fn):
    def timed(*args):
        wall, cpu = time.perf_counter(), time.process_time()
        fn(*args)
        spent.append((time.perf_counter() - wall, time.process_time() - cpu))
    return timed
if hasattr(batch, "_simulator"):
    original = batch._simulator
    def simulator(*args):
        simulate, reason = original(*args)
        return (simulate if simulate is None else timing(simulate)), reason
    batch._simulator = simulator
else:
    from arm_controller.engines import kernels
    kernels.simulate = timing(kernels.simulate)
with limited_threads(1):
    list(run_batch(jobs[:1]))  # load the cached kernels
    spent.clear()
    outcomes = list(run_batch(jobs))
steps = runs * plant.steps
print(json.dumps({"wall": steps / sum(w for w, _ in spent), "cpu": steps / sum(c for _, c in spent),
                  "scores": [list(outcomes[0].scores.position), list(outcomes[0].scores.velocity)]}))
"""


@numba.njit(cache=True, nogil=True)
def _friction(v: float, viscous: float, coulomb: float) -> float:
    """B q' + Qc sign(q'), sign(0) = 0."""
    if v > 0.0:
        return viscous * v + coulomb
    if v < 0.0:
        return viscous * v - coulomb
    return 0.0


@numba.njit(cache=True, nogil=True)
def _accel(pp: np.ndarray, q1: float, q2: float, v1: float, v2: float, f1: float, f2: float
           ) -> tuple[float, float]:
    """q'' of the true arm: M^-1 (f - C q' - G - friction), M, C, G of the 2-link arm (Eq. 26)."""
    a, b, d, g1, g2 = pp[1], pp[2], pp[3], pp[4], pp[5]
    c2 = math.cos(q2)
    h = b * math.sin(q2)
    m12 = d + b * c2
    g12 = g2 * math.cos(q1 + q2)
    n1 = -h * (2.0 * v1 + v2) * v2 + g1 * math.cos(q1) + g12
    n2 = h * v1 * v1 + g12
    m11 = a + 2.0 * b * c2
    r1 = f1 - n1 - _friction(v1, pp[6], pp[7])
    r2 = f2 - n2 - _friction(v2, pp[6], pp[7])
    inv_det = 1.0 / (m11 * d - m12 * m12)
    return (d * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det


@numba.njit(cache=True, nogil=True, forceinline=True)
def fused_plant_step(pp: np.ndarray, k: int, q1: float, q2: float, w1: float, w2: float, bv1: float, bv2: float,
                     big1: float, big2: float, d1: float, d2: float) -> tuple[float, float, float, float, float, float]:
    """The fused loop's plant, step k: backlash (Eq. 12) of the command (big1, big2) from V = (bv1, bv2), then
    RK4 with V - d held, Up at the stage times; the new q, q' and V (inlined into the loop: scalars only)."""
    h, half, w_up = pp[0], pp[8], pp[11]
    hh = 0.5 * h
    hi = big1 + half
    inner = bv1 if bv1 < hi else hi
    lo = big1 - half
    bv1 = inner if inner > lo else lo
    hi = big2 + half
    inner = bv2 if bv2 < hi else hi
    lo = big2 - half
    bv2 = inner if inner > lo else lo
    tau1, tau2 = bv1 - d1, bv2 - d2
    t = k * h
    s0, sm, se = math.sin(w_up * t), math.sin(w_up * (t + hh)), math.sin(w_up * (t + h))
    a1, a2 = _accel(pp, q1, q2, w1, w2, tau1 - pp[9] * s0, tau2 - pp[10] * s0)
    x2q1, x2q2, x2w1, x2w2 = q1 + hh * w1, q2 + hh * w2, w1 + hh * a1, w2 + hh * a2
    b1, b2 = _accel(pp, x2q1, x2q2, x2w1, x2w2, tau1 - pp[9] * sm, tau2 - pp[10] * sm)
    x3q1, x3q2, x3w1, x3w2 = q1 + hh * x2w1, q2 + hh * x2w2, w1 + hh * b1, w2 + hh * b2
    cc1, cc2 = _accel(pp, x3q1, x3q2, x3w1, x3w2, tau1 - pp[9] * sm, tau2 - pp[10] * sm)
    x4q1, x4q2, x4w1, x4w2 = q1 + h * x3w1, q2 + h * x3w2, w1 + h * cc1, w2 + h * cc2
    e1, e2 = _accel(pp, x4q1, x4q2, x4w1, x4w2, tau1 - pp[9] * se, tau2 - pp[10] * se)
    sixth = h / 6.0
    nq1 = q1 + sixth * (w1 + 2.0 * x2w1 + 2.0 * x3w1 + x4w1)
    nq2 = q2 + sixth * (w2 + 2.0 * x2w2 + 2.0 * x3w2 + x4w2)
    nw1 = w1 + sixth * (a1 + 2.0 * b1 + 2.0 * cc1 + e1)
    nw2 = w2 + sixth * (a2 + 2.0 * b2 + 2.0 * cc2 + e2)
    return nq1, nq2, nw1, nw2, bv1, bv2


@numba.njit(cache=True, nogil=True)
def fused_run(pp: np.ndarray, lp: np.ndarray, x0: np.ndarray, ref: np.ndarray, noise: np.ndarray, steps: int,
              dt_ns: int, gain: float, keep: float, pos_err: np.ndarray, vel_err: np.ndarray, effort: np.ndarray,
              wnorm: np.ndarray, final: np.ndarray) -> int:
    """One run of the arm under NFTSMC + TDE; the step where the state became non-finite, or -1."""
    na, nb, nd, ng1, ng2 = lp[0], lp[1], lp[2], lp[3], lp[4]
    alpha, ratio = lp[5], lp[6]
    c11, c12, c21, c22, k1, k2, varpi1, varpi2 = lp[7], lp[8], lp[9], lp[10], lp[11], lp[12], lp[13], lp[14]
    use_guess = lp[15] != 0.0
    q1, q2, w1, w2 = x0[0], x0[1], x0[2], x0[3]
    bv1 = bv2 = 0.0  # backlash output V
    lq1 = lq2 = lv1 = lv2 = 0.0  # the previous sample's q and v
    acc1 = acc2 = 0.0
    g1p = g2p = 0.0  # g_{k-1} of the TDE (Eq. 41)
    y1 = y2 = 0.0
    dt = dt_ns * 1e-9
    inv = 1.0 / dt
    for k in range(steps):
        qd1, qd2, qv1, qv2 = ref[k, 0, 0], ref[k, 0, 1], ref[k, 1, 0], ref[k, 1, 1]
        qa1, qa2 = ref[k, 2, 0], ref[k, 2, 1]
        # Backward differences (Section 4.2): v_k, and a_k once two differences exist.
        if k == 0:
            v1, v2 = (qv1, qv2) if use_guess else (0.0, 0.0)
        else:
            v1, v2 = (q1 - lq1) * inv, (q2 - lq2) * inv
            if k >= 2:
                acc1, acc2 = (v1 - lv1) * inv, (v2 - lv2) * inv
        lq1, lq2, lv1, lv2 = q1, q2, v1, v2
        # Surface (Eq. 28) and O2^-1 (1 + O1) e' (Eq. 31), non-singular form, per joint.
        e, ed = q1 - qd1, v1 - qv1
        pe = abs(e) ** (alpha - 1.0)
        s1 = e + c11 * e * pe
        t1 = 0.0
        if ed != 0.0:
            aed = abs(ed)
            s1 += c21 * ed * aed ** (ratio - 1.0)
            t1 = ed * aed ** (1.0 - ratio) / (ratio * c21)
        t1 = t1 * (1.0 + alpha * c11 * pe)
        e, ed = q2 - qd2, v2 - qv2
        pe = abs(e) ** (alpha - 1.0)
        s2 = e + c12 * e * pe
        t2 = 0.0
        if ed != 0.0:
            aed = abs(ed)
            s2 += c22 * ed * aed ** (ratio - 1.0)
            t2 = ed * aed ** (1.0 - ratio) / (ratio * c22)
        t2 = t2 * (1.0 + alpha * c12 * pe)
        # Nominal model at the measured state; F = -M0^-1 (C0 q' + G0).
        cq2 = math.cos(q2)
        hn = nb * math.sin(q2)
        m12 = nd + nb * cq2
        g12 = ng2 * math.cos(q1 + q2)
        n1 = -hn * (2.0 * v1 + v2) * v2 + ng1 * math.cos(q1) + g12
        n2 = hn * v1 * v1 + g12
        m11 = na + 2.0 * nb * cq2
        inv_det = 1.0 / (m11 * nd - m12 * m12)
        f1, f2 = (nd * -n1 - m12 * -n2) * inv_det, (m11 * -n2 - m12 * -n1) * inv_det
        eq1 = qa1 - f1 - t1 - varpi1 * s1
        eq2 = qa2 - f2 - t2 - varpi2 * s2
        # Delta_hat_k = a_k - g_{k-1} (Eq. 42, L = 1, central), zero until a_k is known.
        d1, d2 = (acc1 - g1p, acc2 - g2p) if k >= 2 else (0.0, 0.0)
        sw1 = 1.0 if s1 > 0.0 else (-1.0 if s1 < 0.0 else 0.0)
        sw2 = 1.0 if s2 > 0.0 else (-1.0 if s2 < 0.0 else 0.0)
        u1 = eq1 - d1 + -k1 * sw1
        u2 = eq2 - d2 + -k2 * sw2
        big1, big2 = m11 * u1 + m12 * u2, m12 * u1 + nd * u2  # U = M0 u
        g1p, g2p = u1 + f1 + 0.0, u2 + f2 + 0.0  # g_k = u_k + F_k + N_hat_k, N_hat = 0
        # The score's low-pass filter of v and the batch engine's outputs.
        if k == 0:
            y1, y2 = v1, v2
        else:
            y1, y2 = keep * y1 + gain * v1, keep * y2 + gain * v2
        pos_err[k, 0], pos_err[k, 1] = q1 - qd1, q2 - qd2
        vel_err[k, 0], vel_err[k, 1] = y1 - qv1, y2 - qv2
        effort[k, 0], effort[k, 1] = big1, big2
        wnorm[k] = 0.0
        nq1, nq2, nw1, nw2, bv1, bv2 = fused_plant_step(pp, k, q1, q2, w1, w2, bv1, bv2, big1, big2, noise[k, 0],
                                                        noise[k, 1])
        if not (math.isfinite(nq1) and math.isfinite(nq2) and math.isfinite(nw1) and math.isfinite(nw2)):
            return k
        q1, q2, w1, w2 = nq1, nq2, nw1, nw2
    final[0], final[1], final[2], final[3] = q1, q2, w1, w2
    return -1


@numba.njit(cache=True, nogil=True, parallel=True)
def fused_simulate(pp: np.ndarray, lp: np.ndarray, x0: np.ndarray, ref: np.ndarray, noise: np.ndarray, steps: int,
                   dt_ns: int, gain: float, keep: float, pos_err: np.ndarray, vel_err: np.ndarray,
                   effort: np.ndarray, wnorm: np.ndarray, final: np.ndarray, failed: np.ndarray) -> None:
    """Every run (a row of ``pp``/``lp``/``x0``) in one parallel loop, as the batch engine's."""
    for r in numba.prange(pp.shape[0]):
        failed[r] = fused_run(pp[r], lp[r], x0[r], ref, noise, steps, dt_ns, gain, keep, pos_err[r], vel_err[r],
                              effort[r], wnorm[r], final[r])


def _coefficients(c: Any, factor: float) -> list[float]:
    """a, b, d, g1, g2 of ``factor`` (M0, C0, G0) from the Table 1 fields of ``c``."""
    return [factor * (c.m1 * c.lc1**2 + c.m2 * (c.l1**2 + c.lc2**2) + c.i1 + c.i2), factor * c.m2 * c.l1 * c.lc2,
            factor * (c.m2 * c.lc2**2 + c.i2), factor * (c.m1 * c.lc1 + c.m2 * c.l1) * c.g, factor * c.m2 * c.lc2 * c.g]


def fused_inputs(plant: PlantConfig, control: NFTSMCTDEConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                         np.ndarray, np.ndarray]:
    """The fused loop's plant row, law row, x0, reference (steps x 3 x 2) and noise (steps x 2)."""
    p = start_on_reference(plant, control.trajectory)
    if not (p.enable_payload and p.payload_mode == "sinusoidal"):
        raise SystemExit("bench/fused.py: the fused loop has the paper's sinusoidal payload only")
    if not (control.tde_delay == 1 and control.tde_alignment == "central" and control.switching == "sign"):
        raise SystemExit("bench/fused.py: the fused loop has tde_delay 1, tde_alignment central, switching sign only")
    scale = p.payload_scale
    pp = np.array([p.dt, *_coefficients(p, 1.0 + p.model_error if p.enable_model_error else 1.0),
                   p.viscous_friction if p.enable_friction else 0.0, p.coulomb_friction if p.enable_friction else 0.0,
                   0.5 * (p.backlash_width if p.enable_backlash else 0.0),
                   scale * p.payload_amplitude[0], scale * p.payload_amplitude[1], p.payload_frequency])
    varpi = (0.0, 0.0)  # NFTSMC + TDE: no varpi s (Eq. 45 without it and N_hat)
    lp = np.array([*_coefficients(control, 1.0), control.alpha, control.ratio, *control.c1, *control.c2,
                   *control.switching_gain(), *varpi, float(control.initial_velocity == "reference")])
    x0 = np.array([*p.initial_position, *p.initial_velocity])
    ref = reference_table(control.trajectory, p.steps, p.dt_ns)
    noise = UniformDisturbance(p.disturbance_bound if p.enable_disturbance else (0.0, 0.0), p.seed).draw(p.steps)
    return pp, lp, x0, ref, noise


class Fused:
    """The fused loop's inputs and outputs for ``runs`` copies of one run."""

    def __init__(self, plant: PlantConfig, control: NFTSMCTDEConfig, runs: int) -> None:
        pp, lp, x0, self.ref, self.noise = fused_inputs(plant, control)
        self.pp, self.lp, self.x0 = np.tile(pp, (runs, 1)), np.tile(lp, (runs, 1)), np.tile(x0, (runs, 1))
        self.steps, self.dt_ns = plant.steps, plant.dt_ns
        self.gain, self.keep = filter_coefficients(sample_spacing(sample_times(2, plant.dt_ns)))
        self.pos_err = np.empty((runs, self.steps, 2))
        self.vel_err = np.empty((runs, self.steps, 2))
        self.effort = np.empty((runs, self.steps, 2))
        self.wnorm = np.empty((runs, self.steps))
        self.final = np.zeros((runs, 4))
        self.failed = np.empty(runs, dtype=np.int64)

    def run(self) -> tuple[float, float]:
        """Wall and CPU seconds of one call of the loop."""
        wall, cpu = time.perf_counter(), time.process_time()
        with numba.parallel_chunksize(1):
            fused_simulate(self.pp, self.lp, self.x0, self.ref, self.noise, self.steps, self.dt_ns, self.gain,
                           self.keep, self.pos_err, self.vel_err, self.effort, self.wnorm, self.final, self.failed)
        return time.perf_counter() - wall, time.process_time() - cpu


def timed_batch(jobs: Sequence[Job]) -> tuple[float, float]:
    """Wall and CPU seconds of the batch engine's compiled loop, called once for ``jobs``."""
    with timed_loops() as spent:
        list(run_batch(jobs))
    return sum(w for w, _ in spent), sum(c for _, c in spent)


def old_rates(tree: Path, duration: float, runs: int) -> dict[str, Any]:
    """One measurement of ``tree``'s batch loop (a process of its own, its venv's interpreter)."""
    python = tree / ".venv" / "bin" / "python"
    done = subprocess.run([str(python), "-c", OLD_CODE, LAW, f"{duration:g}", str(runs)], cwd=tree,
                          capture_output=True, text=True, check=False, timeout=1800,
                          env={**os.environ, "PYTHONPATH": str(tree)})
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench/fused.py: {tree}: the old batch loop failed: {tail}")
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b| (0 when equal)."""
    scale = float(np.max(np.abs(b))) or 1.0
    return float(np.max(np.abs(a - b))) / scale


def check(fused: Fused, jobs: Sequence[Job], tolerance: float) -> dict[str, Any]:
    """The fused loop's numbers against the batch engine's for the same run (SystemExit if they differ)."""
    (outcome,) = run_batch(jobs[:1], arrays=True)
    assert outcome.position_error is not None and outcome.effort is not None and outcome.scores is not None
    fused.run()
    if fused.failed[0] >= 0 or outcome.error:
        raise SystemExit(f"bench/fused.py: a run failed (fused at step {fused.failed[0]}, batch: {outcome.error})")
    velocity = rmse(fused.vel_err[0])
    diffs = {"position_error": relative_difference(fused.pos_err[0], outcome.position_error),
             "effort": relative_difference(fused.effort[0], outcome.effort),
             "velocity_rmse": relative_difference(np.array(velocity), np.array(outcome.scores.velocity))}
    bitwise = (np.array_equal(fused.pos_err[0], outcome.position_error)
               and np.array_equal(fused.effort[0], outcome.effort)
               and tuple(velocity) == tuple(outcome.scores.velocity))
    worst = max(diffs.values())
    if not worst <= tolerance:
        raise SystemExit(f"bench/fused.py: the fused loop differs from the batch engine: {diffs} (> {tolerance:g})")
    return {"bitwise": bitwise, "relative_difference": diffs, "final_state": fused.final[0].tolist(),
            "scores": {"position": list(outcome.scores.position), "velocity": list(outcome.scores.velocity)}}


def measure(rounds: int, runs: int, duration: float, old: Path | None, tolerance: float) -> dict[str, Any]:
    """The rounds (see the module docstring); medians and every round's figures."""
    directory = config_dir()
    plant = load_plant(directory, {"duration": duration, "seed": 0})
    control = load_controller(directory, LAW, {"trajectory": "periodic"})
    assert isinstance(control, NFTSMCTDEConfig)
    jobs = [Job(plant, control)] * runs
    fused = Fused(plant, control, runs)
    steps = runs * plant.steps
    rates: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in ("fused", "batch", "old")}
    old_scores: list[Any] = []
    with limited_threads(1):
        checked = check(fused, jobs, tolerance)  # compiles or loads both loops too

        def run_fused() -> None:
            wall, cpu = fused.run()
            rates["fused"]["wall"].append(steps / wall)
            rates["fused"]["cpu"].append(steps / cpu)

        def run_batch_loop() -> None:
            wall, cpu = timed_batch(jobs)
            rates["batch"]["wall"].append(steps / wall)
            rates["batch"]["cpu"].append(steps / cpu)

        def run_old() -> None:
            assert old is not None
            figures = old_rates(old, duration, runs)
            rates["old"]["wall"].append(figures["wall"])
            rates["old"]["cpu"].append(figures["cpu"])
            old_scores.append(figures["scores"])

        loops: list[Callable[[], None]] = [run_fused, run_batch_loop] + ([run_old] if old is not None else [])
        for r in range(rounds):
            for k in range(len(loops)):
                loops[(r + k) % len(loops)]()
            print(f"round {r + 1}: " + ", ".join(f"{name} {v['wall'][-1]:,.0f}" for name, v in rates.items()
                                                 if v["wall"]) + " steps/s", file=sys.stderr, flush=True)
    medians = {name: {kind: statistics.median(v) for kind, v in figures.items() if v}
               for name, figures in rates.items() if figures["wall"]}
    return {"law": LAW, "steps_per_run": plant.steps, "runs": runs, "rounds": rounds, "medians": medians,
            "rounds_figures": rates, "check": checked, "old_tree": str(old) if old else None,
            "old_scores": old_scores[0] if old_scores else None, "load_average": os.getloadavg()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--old", type=Path, default=None, help="a checkout of an older tree (with its .venv) to time")
    parser.add_argument("--rounds", type=int, default=5, help="rounds; the medians are printed (default 5)")
    parser.add_argument("--runs", type=int, default=4, help="runs per loop call (default 4)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument("--tolerance", type=float, default=1e-12, help="relative agreement required (default 1e-12)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.runs < 1 or not args.duration > 0:
        parser.error("--rounds and --runs must be >= 1 and --duration > 0")
    if args.old is not None and not (args.old / ".venv" / "bin" / "python").exists():
        parser.error(f"--old {args.old}: no .venv/bin/python (run `make setup` there)")
    out = measure(args.rounds, args.runs, args.duration, args.old.resolve() if args.old else None, args.tolerance)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    m, c = out["medians"], out["check"]
    print(f"bench/fused.py: {LAW}, periodic, {args.duration:g} s ({out['steps_per_run']:,} steps) x {args.runs} runs "
          f"per call, one thread; medians of {args.rounds} rounds; load average {out['load_average'][0]:.2f}")
    same = ("bit for bit" if c["bitwise"]
            else "to " + ", ".join(f"{k} {v:.1e}" for k, v in c["relative_difference"].items()))
    print(f"   check: the fused loop's position error, command and velocity RMSE equal the batch engine's {same}")
    for name, label in (("fused", "hand-fused bound"), ("batch", "batch kernel loop"), ("old", "old tree's loop")):
        if name in m:
            print(f"   {label:18s} {m[name]['wall']:>12,.0f} steps/s per core ({m[name]['cpu']:,.0f} per CPU s)")
    for kind in ("wall", "cpu"):
        line = f"   batch / fused {m['batch'][kind] / m['fused'][kind]:.2f} (target >= 0.8)"
        if "old" in m:
            line += f", batch / old {m['batch'][kind] / m['old'][kind]:.2f} (target >= 1)"
        print(line + (" per wall s" if kind == "wall" else " per CPU s"))
    rounds = out["rounds_figures"]
    for other, target in (("fused", 0.8), ("old", 1.0)):
        if rounds[other]["cpu"]:
            paired = statistics.median(b / o for b, o in zip(rounds["batch"]["cpu"], rounds[other]["cpu"], strict=True))
            print(f"   batch / {other} {paired:.2f} per CPU s, the median of the rounds' own ratios "
                  f"(target >= {target:g}; a round's loops run within seconds of each other)")
    if out["old_scores"] is not None:
        new = c["scores"]
        diff = max(abs(a - b) / abs(b) for a, b in zip([*out["old_scores"][0], *out["old_scores"][1]],
                                                       [*new["position"], *new["velocity"]], strict=True))
        print(f"   old tree's RMSEs vs this tree's: max relative difference {diff:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
