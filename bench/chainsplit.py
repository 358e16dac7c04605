#!/usr/bin/env python3
"""Where a URDF arm's step goes: the chain's kernels, the plant's stage and step, the law, one by one.

CPU ns per call for the arm of ``--config-dir`` (default the UR5e, ``config/arms/ur5e``), each
cell a compiled loop over borrowed arrays (as the batch engine's loop holds them), timed in
interleaved rounds, medians printed:

* ``joint_rotations``, ``_crba``, ``_rnea`` (q'' = 0), ``cholesky_solve_into``: the chain's
  kernels (:mod:`arm_sim.chain`), each alone on one state;
* ``model.mass_and_bias``: the three kernels above as the plant and the laws call them;
* ``plant.chain_acceleration``: one RK4 stage (the model, friction, the solve);
* ``plant.integrate_joints``: one RK4 step of four stages;
* the proposed law's ``step`` alone (nftsmc_arbnn, periodic, fed its reference with a small
  offset), and its nominal-model call alone (``model.mass_bias_solved``).

A step of the batch engine is about four stages, the law and the record of the sample.
The figures of a cell alone are lower bounds: in a loop of one call a CPU overlaps
successive calls, which a step's chain of dependent stages does not allow.

Usage (from the repository root)::

    python bench/chainsplit.py [--config-dir config/arms/ur5e] [--rounds 7] [--calls 200000]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np

if __package__ in (None, ""):  # run as a script: make `arm_controller` and `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arm_controller.controllers.nftsmc import kernel
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import reference_table, start_on_reference
from arm_sim import chain, model, plant
from arm_sim import payload as payloads
from arm_sim.jit import borrowed

UR5E = Path(__file__).resolve().parents[1] / "config" / "arms" / "ur5e"
LAW = "nftsmc_arbnn"


@numba.njit(nogil=True)
def _rotations(m: Any, q: Any, s: Any, calls: int) -> None:
    m, q, s = borrowed((m, q, s))
    for _ in range(calls):
        q[0] += 1e-12
        chain.joint_rotations(m, model.HEADER, q, s)


@numba.njit(nogil=True)
def _crba(m: Any, q: Any, s: Any, out: Any, calls: int) -> None:
    m, q, s, out = borrowed((m, q, s, out))
    chain.joint_rotations(m, model.HEADER, q, s)
    for _ in range(calls):
        chain._crba(m, model.HEADER, q.shape[0], out, s)


@numba.njit(nogil=True)
def _rnea(m: Any, q: Any, s: Any, out: Any, calls: int) -> None:
    m, q, s, out = borrowed((m, q, s, out))
    chain.joint_rotations(m, model.HEADER, q, s)
    for _ in range(calls):
        q[0] += 1e-12
        chain._rnea(m, model.HEADER, q, q, False, out, s)


@numba.njit(nogil=True)
def _cholesky(mass: Any, b: Any, low: Any, out: Any, calls: int) -> None:
    mass, b, low, out = borrowed((mass, b, low, out))
    for _ in range(calls):
        b[0] += 1e-12
        chain.cholesky_solve_into(mass, b, low, out)


@numba.njit(nogil=True)
def _mass_and_bias(m: Any, q: Any, v: Any, mass: Any, bias: Any, work: Any, calls: int) -> None:
    m, q, v, mass, bias, work = borrowed((m, q, v, mass, bias, work))
    for _ in range(calls):
        q[0] += 1e-12
        model.mass_and_bias(m, q, v, mass, bias, work)


@numba.njit(nogil=True)
def _stage(p: Any, q: Any, v: Any, f: Any, mass: Any, bias: Any, out: Any, work: Any, calls: int) -> None:
    p, q, v, f, mass, bias, out, work = borrowed((p, q, v, f, mass, bias, out, work))
    for _ in range(calls):
        q[0] += 1e-12
        plant.chain_acceleration(p, q, v, f, mass, bias, out, work)


@numba.njit(nogil=True)
def _step(p: Any, x: Any, applied: Any, d: Any, calls: int) -> None:
    p, x, applied, d = borrowed((p, x, applied, d))
    q0 = x[0]
    for k in range(calls):
        x[0] = q0
        plant.integrate_joints(p, k, x, applied, d)


@numba.njit(nogil=True)
def _law(lp: Any, state: Any, ref: Any, out: Any, calls: int, dt_ns: int) -> float:
    lp, state, ref, out = borrowed((lp, state, ref, out))
    n = ref.shape[2]
    q = np.zeros(n)
    total = 0.0
    for k in range(calls):
        row = k % ref.shape[0]
        for j in range(n):
            q[j] = ref[row, 0, j] + 1e-4 * math.sin(k * 1e-3 + j)
        kernel.step(lp, state, k * dt_ns, q, ref[row], out)
        total += out[0, 0]
    return total


@numba.njit(nogil=True)
def _law_model(m: Any, ref: Any, mass: Any, bias: Any, solved: Any, work: Any, calls: int) -> float:
    m, ref, mass, bias, solved, work = borrowed((m, ref, mass, bias, solved, work))
    n = ref.shape[2]
    q = np.zeros(n)
    for k in range(calls):
        row = k % ref.shape[0]
        for j in range(n):
            q[j] = ref[row, 0, j] + 1e-4 * math.sin(k * 1e-3 + j)
        model.mass_bias_solved(m, q, ref[row, 1], mass, bias, solved, work)
    return float(solved[0])


def cells(directory: Path, calls: int) -> dict[str, Callable[[int], object]]:
    """Per cell, a function of the number of calls."""
    config = load_plant(directory, {"duration": 1.0, "seed": 0})
    n = config.joints
    p = plant.pack(config)
    m = p[plant.P_PAYLOAD + payloads.parameter_count(n):].copy()
    if m[0] != model.CHAIN:
        raise SystemExit(f"bench/chainsplit.py: {directory}: the arm is not a URDF chain (the closed form)")
    q, v = np.linspace(0.1, 0.6, n), np.linspace(-0.3, 0.4, n)
    work, mass, bias = np.empty(model.work_size(m)), np.empty((n, n)), np.empty(n)
    model.mass_and_bias(m, q, v, mass, bias, work)
    control = load_controller(directory, LAW, {"trajectory": "periodic"})
    start = start_on_reference(config, control.trajectory)
    ref = reference_table(control.trajectory, start.steps, start.dt_ns, n)
    lp = kernel.pack(control, n)
    m0 = lp[int(lp[kernel.P_MODEL_AT]):].copy()
    x = np.concatenate([q, v])
    return {
        "joint_rotations": lambda c: _rotations(m, q.copy(), np.empty(model.work_size(m)), c),
        "_crba": lambda c: _crba(m, q, np.empty(model.work_size(m)), np.empty((n, n)), c),
        "_rnea": lambda c: _rnea(m, q.copy(), np.empty(model.work_size(m)), np.empty(n), c),
        "cholesky_solve_into": lambda c: _cholesky(mass, bias.copy(), np.empty(n * n), np.empty(n), c),
        "model.mass_and_bias": lambda c: _mass_and_bias(m, q.copy(), v, np.empty((n, n)), np.empty(n),
                                                        np.empty(model.work_size(m)), c),
        "plant.chain_acceleration (a stage)": lambda c: _stage(p, q.copy(), v, bias.copy(), np.empty((n, n)),
                                                               np.empty(n), np.empty(n), np.empty(model.work_size(m)),
                                                               c),
        "plant.integrate_joints (a step)": lambda c: _step(p, x.copy(), bias.copy(), np.zeros(n), max(1, c // 4)),
        f"{LAW} step": lambda c: _law(lp, kernel.initial(lp), ref, np.zeros((2 + 7, n)), c, start.dt_ns),
        "   its model.mass_bias_solved": lambda c: _law_model(m0, ref, np.empty((n, n)), np.empty(n), np.empty(n),
                                                              np.empty(model.work_size(m0)), c),
    }


def measure(directory: Path, rounds: int, calls: int) -> dict[str, float]:
    """CPU ns per call of every cell, medians of ``rounds`` interleaved rounds."""
    found = cells(directory, calls)
    for cell in found.values():
        cell(10)  # compile or load
    times: dict[str, list[float]] = {name: [] for name in found}
    for _ in range(rounds):
        for name, cell in found.items():
            count = max(1, calls // 4) if "integrate_joints" in name else calls
            start = time.process_time()
            cell(calls)
            times[name].append((time.process_time() - start) / count * 1e9)
    return {name: statistics.median(values) for name, values in times.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--config-dir", type=Path, default=UR5E, help="the arm's configs (default: the UR5e)")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds; medians printed (default 7)")
    parser.add_argument("--calls", type=int, default=200_000, help="calls per cell and round (default 200000)")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.calls < 1:
        parser.error("--rounds and --calls must be >= 1")
    figures = measure(args.config_dir.resolve(), args.rounds, args.calls)
    print(f"bench/chainsplit.py: {args.config_dir}, CPU ns per call, medians of {args.rounds} rounds, "
          f"load average {os.getloadavg()[0]:.2f}")
    for name, ns in figures.items():
        print(f"  {name:40s} {ns:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
