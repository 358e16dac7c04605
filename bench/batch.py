#!/usr/bin/env python3
"""Batch engine throughput beside the in-process engine's, measured in the same run.

1. **Kernel, per core**: the proposed controller (nftsmc_arbnn, periodic, 10 s = 100 000
   steps) on the batch engine with one thread, ``--runs`` runs per repeat: steps/s of the
   compiled loop alone, and of the whole ``run_batch`` call (packing, drawing the noise,
   scoring). Beside it the in-process engine's steps/s on the same run
   (``RunResult.wall_s``, its loop alone). Target: >= 1e6 steps/s per core.
2. **Whole command**: ``arm-experiment --engine batch --seeds 0-9 --format json`` (4
   controllers x 2 trajectories x 10 seeds x 10 s = 80 runs, 8e6 steps), start-up
   included, as a subprocess on every core, with the compiled kernels cached (a first,
   untimed run fills the cache). Beside it the in-process engine's steps/s for the same
   80 runs, *extrapolated*: the in-process command with one seed (8 runs) is timed, and
   its start-up (the same command with 2-step runs) is taken off before scaling by 10,
   so the in-process figure is not charged ten start-ups. Target: >= 15x.
3. **First run**: the same batch command with an empty kernel cache (compiling included).

Every figure is the median of ``--repeats``; the in-process commands run ``--slow-repeats``
times (default 1: they are slow).

Usage (from the repository root)::

    python bench/batch.py [--repeats 5] [--slow-repeats 1] [--runs 4] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from arm_controller.engines import batch as batch_engine
from arm_controller.engines.batch import Job, limited_threads, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir

STEPS = 100_000
SEEDS = 10
CELLS = 8  # 4 controllers x 2 trajectories


@contextmanager
def timed_loops() -> Iterator[list[tuple[float, float]]]:
    """While open, every call of the batch engine's compiled loop appends its (wall, CPU) seconds
    to the list it yields: the loop's own time, without the engine's set-up around it."""
    original = batch_engine._simulator
    spent: list[tuple[float, float]] = []

    def timed_simulator(*args: Any) -> Any:
        simulate, reason = original(*args)
        if simulate is None:
            return simulate, reason

        def timed(*loop_args: Any) -> None:
            wall, cpu = time.perf_counter(), time.process_time()
            simulate(*loop_args)
            spent.append((time.perf_counter() - wall, time.process_time() - cpu))

        return timed, reason

    batch_engine._simulator = timed_simulator  # type: ignore[assignment]
    try:
        yield spent
    finally:
        batch_engine._simulator = original  # type: ignore[assignment]


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def kernel_rates(runs: int, repeats: int) -> dict[str, Any]:
    """Steps/s on one thread, the compiled loop alone and the whole run_batch call, and the
    in-process rate, repeats interleaved; per wall second and per CPU second of the process."""
    directory = config_dir()
    plant = load_plant(directory, {"duration": 10.0, "seed": 0})
    control = load_controller(directory, "nftsmc_arbnn", {"trajectory": "periodic"})
    jobs = [Job(plant, control)] * runs
    loop, whole, local, loop_cpu, local_cpu = [], [], [], [], []
    with timed_loops() as spent, limited_threads(1):
        list(run_batch(jobs[:1]))  # load the cached kernels
        for _ in range(repeats):
            spent.clear()
            started = time.perf_counter()
            list(run_batch(jobs))
            whole.append(runs * plant.steps / (time.perf_counter() - started))
            loop.append(runs * plant.steps / sum(w for w, _ in spent))
            loop_cpu.append(runs * plant.steps / sum(c for _, c in spent))
            cpu = time.process_time()
            result = run_inprocess(plant, control)
            local_cpu.append(plant.steps / (time.process_time() - cpu))
            local.append(plant.steps / result.wall_s)
    return {"kernel_steps_per_s_per_core": _median(loop), "batch_call_steps_per_s_per_core": _median(whole),
            "inprocess_steps_per_s": _median(local), "kernel_steps_per_cpu_s": _median(loop_cpu),
            "inprocess_steps_per_cpu_s": _median(local_cpu), "runs_per_repeat": runs, "repeats": repeats}


CPU_SECONDS: list[float] = []  # of every command, in order


def _command(engine: str, seeds: str, duration: float, env: dict[str, str] | None = None) -> float:
    """Wall seconds of one arm-experiment command (a subprocess: start-up included); its CPU
    seconds go to CPU_SECONDS."""
    cmd = [sys.executable, "-m", "arm_controller.cli.experiment", "--engine", engine, "--seeds", seeds,
           "--duration", str(duration), "--format", "json", "--no-progress"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, timeout=3600)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU_SECONDS.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"bench/batch.py: {' '.join(cmd)} failed: {proc.stderr.strip()}")
    runs = json.loads(proc.stdout)["runs"]
    if len(runs) != CELLS * (SEEDS if "-" in seeds else 1):
        raise SystemExit(f"bench/batch.py: {' '.join(cmd)}: {len(runs)} runs")
    return wall


def command_rates(repeats: int, slow_repeats: int) -> dict[str, Any]:
    """The 80-run batch command against the in-process engine's extrapolated rate."""
    seeds = f"0-{SEEDS - 1}"
    _command("batch", seeds, 10.0)  # fill the kernel cache
    batch = [_command("batch", seeds, 10.0) for _ in range(repeats)]
    batch_cpu = _median(CPU_SECONDS[-repeats:])
    steps = CELLS * SEEDS * STEPS
    one_seed = [_command("inprocess", "0", 10.0) for _ in range(slow_repeats)]
    start_up = [_command("inprocess", "0", 2e-4) for _ in range(repeats)]
    t8, s = _median(one_seed), _median(start_up)
    inprocess_80 = s + SEEDS * (t8 - s)
    with tempfile.TemporaryDirectory(prefix="arm-bench-numba-") as cache:
        cold = _command("batch", seeds, 10.0, env={**os.environ, "NUMBA_CACHE_DIR": cache})
    return {"batch_wall_s": _median(batch), "batch_steps_per_s": steps / _median(batch), "batch_cpu_s": batch_cpu,
            "inprocess_one_seed_wall_s": t8, "inprocess_start_up_s": s,
            "inprocess_80_wall_s_extrapolated": inprocess_80,
            "inprocess_steps_per_s": steps / inprocess_80, "ratio": inprocess_80 / _median(batch),
            "batch_first_run_wall_s": cold, "repeats": repeats, "slow_repeats": slow_repeats}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--repeats", type=int, default=5, help="repeats of each fast measurement (median)")
    parser.add_argument("--slow-repeats", type=int, default=1, help="repeats of the in-process command (median)")
    parser.add_argument("--runs", type=int, default=4, help="runs per repeat of the kernel measurement")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.slow_repeats < 1 or args.runs < 1:
        parser.error("--repeats, --slow-repeats and --runs must be >= 1")
    kernel = kernel_rates(args.runs, args.repeats)
    command = command_rates(args.repeats, args.slow_repeats)
    if args.json:
        print(json.dumps({"kernel": kernel, "command": command, "cpus": os.cpu_count()}, indent=2))
        return 0
    k, c = kernel, command
    print(f"bench/batch.py: medians of {args.repeats} repeats ({args.slow_repeats} for the in-process commands), "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    print("1. proposed controller (nftsmc_arbnn, periodic, 10 s), one core:")
    print(f"   batch kernel loop     {k['kernel_steps_per_s_per_core']:>12,.0f} steps/s per core (target >= 1,000,000)")
    print(f"   batch run_batch call  {k['batch_call_steps_per_s_per_core']:>12,.0f} steps/s per core "
          "(packing, noise, scores included)")
    print(f"   in-process engine     {k['inprocess_steps_per_s']:>12,.0f} steps/s            -> kernel "
          f"{k['kernel_steps_per_s_per_core'] / k['inprocess_steps_per_s']:.1f}x")
    print(f"   per CPU second: kernel {k['kernel_steps_per_cpu_s']:,.0f}, in-process "
          f"{k['inprocess_steps_per_cpu_s']:,.0f} -> "
          f"{k['kernel_steps_per_cpu_s'] / k['inprocess_steps_per_cpu_s']:.1f}x "
          "(repeats interleaved; CPU time does not count what other processes take)")
    print(f"2. arm-experiment --seeds 0-{SEEDS - 1}: 80 runs x 10 s = 8,000,000 steps, start-up included:")
    print(f"   --engine batch        {c['batch_steps_per_s']:>12,.0f} steps/s  ({c['batch_wall_s']:.2f} s wall, "
          f"all cores, kernels cached; {c['batch_cpu_s']:.1f} CPU s)")
    print(f"   --engine inprocess    {c['inprocess_steps_per_s']:>12,.0f} steps/s  "
          f"({c['inprocess_80_wall_s_extrapolated']:.1f} s wall EXTRAPOLATED from --seeds 0 (8 runs, "
          f"{c['inprocess_one_seed_wall_s']:.1f} s) minus start-up ({c['inprocess_start_up_s']:.2f} s), times 10, "
          "plus one start-up)")
    print(f"   ratio                 {c['ratio']:>12.1f}x (target >= 15x)")
    print(f"3. the same batch command with an empty kernel cache (compiling): {c['batch_first_run_wall_s']:.1f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
