#!/usr/bin/env python3
"""Where the batch loop's time goes: the loop, the law alone, the plant alone, beside the fused bound.

CPU ns per step of nftsmc_tde on the paper's arm (periodic reference), each a compiled loop
in this one process, timed in interleaved rounds (the machine's speed drifts by tens of
per cent over minutes here, so only figures of one invocation compare):

* **fused loop**: :func:`bench.fused.fused_run`, the hand-fused bound;
* **fused plant**: the fused loop's plant part alone (backlash, payload, RK4 of ``_accel``),
  fed a fixed command;
* **run_span**: the batch engine's loop (:mod:`arm_controller.engines.loop`), law and plant;
* **law**: the law's compiled ``step`` alone over borrowed arrays, fed the reference with
  a small offset as its measured position;
* **plant**: :func:`arm_sim.plant.advance` alone, fed the fixed command of the fused plant.

It also prints how many reference-count call sites (``NRT_incref``/``NRT_decref``) the
optimised IR of ``run_span``'s own function has (``--ir``; compiles it afresh in a
temporary cache, so it takes about a minute).

Usage (from the repository root)::

    python bench/split.py [--rounds 7] [--duration 5] [--ir]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np

if __package__ in (None, ""):  # run as a script: make `arm_controller` and `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arm_controller.controllers.nftsmc import kernel
from arm_controller.engines import loop
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import reference_table, start_on_reference
from arm_controller.paths import config_dir
from arm_sim import jit, plant
from arm_sim.disturbance import UniformDisturbance
from bench.fused import LAW, Fused, fused_plant_step, fused_run

borrowed = jit.borrowed


@numba.njit(nogil=True)
def law_loop(lp: Any, state: Any, ref: Any, out: Any, steps: int, dt_ns: int) -> float:
    """The law's step alone, ``steps`` samples on the reference plus a small offset."""
    lp, state, ref, out = borrowed(lp), borrowed(state), borrowed(ref), borrowed(out)
    q = np.zeros(2)
    total = 0.0
    for k in range(steps):
        q[0] = ref[k, 0, 0] + 1e-4 * math.sin(k * 1e-3)
        q[1] = ref[k, 0, 1]
        kernel.step(lp, state, k * dt_ns, q, ref[k], out)
        total += out[0, 0]
    return total


@numba.njit(nogil=True)
def plant_loop(pp: Any, x: Any, applied: Any, command: Any, noise: Any, steps: int) -> float:
    """The project's plant alone under a fixed command."""
    pp, x, applied, command, noise = borrowed(pp), borrowed(x), borrowed(applied), borrowed(command), borrowed(noise)
    for k in range(steps):
        command[0] = 0.1 * math.sin(k * 1e-3)
        command[1] = 0.05
        plant.advance(pp, k, x, applied, command, noise[k])
    return float(x[0])


@numba.njit(nogil=True)
def fused_plant(pp: Any, x0: Any, noise: Any, steps: int) -> float:
    """The fused loop's plant alone (:func:`bench.fused.fused_plant_step`), under the same fixed command."""
    q1, q2, w1, w2 = x0[0], x0[1], x0[2], x0[3]
    bv1 = bv2 = 0.0
    for k in range(steps):
        q1, q2, w1, w2, bv1, bv2 = fused_plant_step(pp, k, q1, q2, w1, w2, bv1, bv2, 0.1 * math.sin(k * 1e-3), 0.05,
                                                    noise[k, 0], noise[k, 1])
    return q1


def cells(duration: float) -> tuple[int, dict[str, Callable[[], float]]]:
    """The number of steps and, per cell, a function returning one timing (CPU ns per step)."""
    plant_config = load_plant(config_dir(), {"duration": duration, "seed": 0})
    control = load_controller(config_dir(), LAW, {"trajectory": "periodic"})
    p = start_on_reference(plant_config, control.trajectory)
    steps = p.steps
    ref = reference_table(control.trajectory, steps, p.dt_ns)
    lp, pp = kernel.pack(control, 2), plant.pack(p)
    noise = UniformDisturbance(p.disturbance_bound if p.enable_disturbance else (0.0, 0.0), p.seed).draw(steps)
    still = np.zeros((steps, 2))
    x0 = np.array([*p.initial_position, *p.initial_velocity])
    fused = Fused(plant_config, control, 1)
    found = loop.module(kernel.KERNEL, jit.cache_dir() / "loops")
    assert found is not None

    def per_step(run: Callable[[], object]) -> float:
        start = time.process_time()
        run()
        return (time.process_time() - start) / steps * 1e9

    def span() -> object:
        out, x = np.zeros((2 + 7, 2)), x0.copy()
        scratch = np.empty((3, steps, 2))
        return found.run_span(pp, x, np.zeros(2), lp, found.law_initial(lp), out, np.zeros(2), np.zeros(2), ref,
                              noise, 0, steps, p.dt_ns, fused.gain, fused.keep, scratch[0], scratch[1], scratch[2],
                              np.zeros(steps), np.empty((0, 1, 1)), False, np.zeros(1, dtype=np.int64))

    return steps, {
        "fused loop": lambda: per_step(lambda: fused_run(
            fused.pp[0], fused.lp[0], fused.x0[0], fused.ref, fused.noise, steps, fused.dt_ns, fused.gain, fused.keep,
            fused.pos_err[0], fused.vel_err[0], fused.effort[0], fused.wnorm[0], fused.final[0])),
        "run_span": lambda: per_step(span),
        "law alone": lambda: per_step(lambda: law_loop(lp, kernel.initial(lp), ref, np.zeros((2 + 7, 2)), steps,
                                                       p.dt_ns)),
        "fused plant": lambda: per_step(lambda: fused_plant(fused.pp[0], x0, still, steps)),
        "plant alone": lambda: per_step(lambda: plant_loop(pp, x0.copy(), np.zeros(2), np.zeros(2), still, steps)),
    }


IR_CODE = r"""
import re
from arm_controller.controllers.nftsmc import kernel
from arm_controller.engines import loop
from arm_sim import jit
from bench.split import cells
found = loop.module(kernel.KERNEL, jit.cache_dir() / "loops")
cells(0.001)[1]["run_span"]()  # compiles it, IR kept (nothing in the cache yet)
for ir in found.run_span.inspect_llvm().values():
    body = ir.split("\ndefine ")
    own = [b for b in body if re.match(r"[^@]*@_ZN\d+arm_loop_\w+run_span", b)]
    print(sum(len(re.findall(r"call void @NRT_(incref|decref)", b)) for b in own[:1]))
"""


def ir_count() -> int:
    """NRT_incref/NRT_decref call sites in run_span's own optimised function (a fresh cache: IR is kept)."""
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as cache:
        done = subprocess.run([sys.executable, "-c", IR_CODE], cwd=root, capture_output=True, text=True, check=True,
                              env={**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(root)}, timeout=900)
    return int(done.stdout.strip().splitlines()[-1])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds; medians printed (default 7)")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per timing (default 5)")
    parser.add_argument("--ir", action="store_true", help="also count run_span's reference-count call sites")
    args = parser.parse_args(argv)
    steps, timed = cells(args.duration)
    for run in timed.values():
        run()  # compile or load
    spent: dict[str, list[float]] = {name: [] for name in timed}
    for _ in range(args.rounds):
        for name, run in timed.items():
            spent[name].append(run())
    fused = spent["fused loop"]
    print(f"bench/split.py: {LAW}, periodic, {steps:,} steps per timing, medians of {args.rounds} interleaved rounds,"
          f" load average {os.getloadavg()[0]:.2f}; CPU ns per step (and per fused-loop step)")
    for name, values in spent.items():
        ratio = statistics.median(v / f for v, f in zip(values, fused, strict=True))
        print(f"   {name:<12} {statistics.median(values):7.0f} ns  {ratio:5.2f}")
    if args.ir:
        print(f"   run_span's own function: {ir_count()} NRT_incref/NRT_decref call sites in its optimised IR")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
