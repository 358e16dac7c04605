#!/usr/bin/env python3
"""Any arm's speed (issue "Any arm", its "Numbers to reach"), both figures measured in one run.

(a) **6-DOF**: the proposed law (nftsmc_arbnn, periodic) on the UR5e (``config/arms/ur5e``) in the
    batch engine, one thread: steps/s of the compiled loop (plant with every disturbance, RK4 over
    the chain's dynamics, and the law with its nominal model), beside a loop driven from Python
    that calls Pinocchio's ``pin.aba`` four times a step (RK4) on the same URDF, same dt and number
    of steps, with a trivial PD law: a lower bound of what a Pinocchio-based loop costs (no
    disturbances, no model-based law). Target: >= 5x. Beside them the plant alone (``advance``:
    backlash and RK4 over the chain, the command held at the UR5e's gravity torque at the start,
    no noise) in a compiled loop, and the time per step 5x the Pinocchio loop leaves: the plant
    alone already needs more than that budget.
(b) **The paper's arm through the URDF path**: the same law on the paper's arm with
    ``model_urdf: two_link.urdf`` beside the closed form (``model_urdf`` empty), batch engine, one
    thread. Target: >= 0.9x. The URDF is recognised as the closed form's shape and evaluated so
    (``model_closed_form``, :func:`arm_sim.model.closed_form_of`); the row below it keeps the
    chain's algorithms (``model_closed_form: false``), the figure of any other arm's URDF path.

Steps/s per CPU second of the process (``time.process_time``: what the loop itself used, so
another process on the machine does not count) and per wall second; medians of ``--repeats``,
the cells interleaved in each repeat.

``--old TREE`` (a checkout of an older tree with this script, e.g. ``git worktree add /tmp/old
<commit>``) times that tree's (a) batch cell and plant alone in a process of its own once per
repeat, beside this tree's, and prints the medians of the repeats' own ratios (the machine's
speed drifts between repeats; within one it moves less). The old tree runs with
``TREE/.venv/bin/python`` if it has one, else with this interpreter and ``PYTHONPATH=TREE``.

Usage (from the repository root)::

    python bench/anyarm.py [--repeats 5] [--duration 10] [--old TREE] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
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

import numpy as np

from arm_controller.engines.batch import Job, limited_threads, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.paths import config_dir
from arm_sim import plant as arm_plant
from arm_sim.model import urdf_path
from bench.batch import timed_loops

UR5E = Path(__file__).resolve().parents[1] / "config" / "arms" / "ur5e"
LAW = "nftsmc_arbnn"


def batch_rate(job: Job) -> tuple[float, float]:
    """(steps per CPU second, steps per wall second) of the batch engine's compiled loop on ``job``."""
    with timed_loops() as spent:
        list(run_batch([job]))
    (wall, cpu), = spent
    return job.plant.steps / cpu, job.plant.steps / wall


def pinocchio_loop(urdf: Path, dt: float, steps: int) -> Callable[[], tuple[float, float]]:
    """A loop of ``steps`` RK4 steps of ``pin.aba`` on ``urdf`` with a PD law toward the periodic
    reference of docs/arms.md (0.5 sin(t + j pi/2)), driven from Python; its rate when called."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    n = model.nv
    phase = np.arange(n) * (math.pi / 2)
    # PD gains per joint scaled by M's diagonal at the start (the wrist's 1e-4 kg m^2 would make
    # one set of gains too stiff for RK4 at this dt): closed-loop rates of about 10-20 rad/s
    inertia = np.diag(pin.crba(model, data, 0.5 * np.sin(phase))).copy()
    kp, kd = 100.0 * inertia, 20.0 * inertia

    def run() -> tuple[float, float]:
        q, v = 0.5 * np.sin(phase), 0.5 * np.cos(phase)
        cpu, wall = time.process_time(), time.perf_counter()
        for k in range(steps):
            tau = kp * (0.5 * np.sin(k * dt + phase) - q) - kd * v  # the trivial law, held over the step
            a1 = pin.aba(model, data, q, v, tau)
            q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
            a2 = pin.aba(model, data, q2, v2, tau)
            q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
            a3 = pin.aba(model, data, q3, v3, tau)
            q4, v4 = q + dt * v3, v + dt * a3
            a4 = pin.aba(model, data, q4, v4, tau)
            q = q + (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        if not np.all(np.isfinite(q)):
            raise SystemExit("bench/anyarm.py: the Pinocchio loop diverged")
        return steps / cpu, steps / wall

    return run


def plant_loop(config: Any) -> Callable[[], tuple[float, float]]:
    """The plant alone on ``config``'s arm: ``config.steps`` calls of the compiled ``advance`` from a
    compiled loop (the command held at G(q0), no noise); its rate when called."""
    import numba

    from arm_sim import model

    @numba.njit(nogil=True)
    def steps_of(p: Any, x: Any, command: Any, steps: int) -> bool:
        applied, noise = np.zeros(command.shape[0]), np.zeros(command.shape[0])
        k = 0
        while k < steps and arm_plant.advance(p, k, x, applied, command, noise):  # (numba: no generator)
            k += 1
        return k == steps

    p = arm_plant.pack(config)
    n = model.joints(config)
    x0 = np.concatenate([np.asarray(config.start()[0], dtype=float), np.zeros(n)])
    mass, gravity = np.empty((n, n)), np.empty(n)
    true = model.pack(config, arm_plant.model_factor(config))
    model.mass_and_bias(true, x0[:n], np.zeros(n), mass, gravity, np.empty(model.work_size(true)))
    steps_of(p, x0.copy(), gravity, 10)  # compile

    def run() -> tuple[float, float]:
        x = x0.copy()
        cpu, wall = time.process_time(), time.perf_counter()
        finite = steps_of(p, x, gravity, config.steps)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        if not finite:
            raise SystemExit("bench/anyarm.py: the plant-alone loop diverged")
        return config.steps / cpu, config.steps / wall

    return run


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


# What an old tree's process runs (its own bench/anyarm.py): the (a) batch cell and the plant alone.
OLD_CODE = """
import dataclasses, json, sys
from bench.anyarm import LAW, UR5E, batch_rate, plant_loop
from arm_controller.engines.batch import Job, limited_threads, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
plant = load_plant(UR5E, {"duration": float(sys.argv[1]), "seed": 0})
job = Job(plant, load_controller(UR5E, LAW, {"trajectory": "periodic"}))
with limited_threads(1):
    list(run_batch([dataclasses.replace(job, plant=dataclasses.replace(plant, duration=0.01))]))  # load
    batch = batch_rate(job)
alone = plant_loop(dataclasses.replace(plant, enable_disturbance=False, enable_payload=False))()
print(json.dumps({"ur5e_batch": batch, "ur5e_plant": alone}))
"""


def old_cells(tree: Path, duration: float) -> dict[str, tuple[float, float]]:
    """The old tree's (a) batch cell and plant alone, (steps/CPU s, steps/wall s) each, in a process of its own."""
    venv = tree / ".venv" / "bin" / "python"
    python = str(venv) if venv.exists() else sys.executable
    done = subprocess.run([python, "-c", OLD_CODE, str(duration)], check=False, cwd=tree, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(tree)}, timeout=900)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench/anyarm.py: {tree}: the old tree's cells failed: {tail}")
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    return {name: (float(r[0]), float(r[1])) for name, r in figures.items()}


def measure(repeats: int, duration: float, old: Path | None = None) -> dict[str, Any]:
    """Every cell's rates, medians of ``repeats`` interleaved repeats."""
    ur5e_plant = load_plant(UR5E, {"duration": duration, "seed": 0})
    ur5e = Job(ur5e_plant, load_controller(UR5E, LAW, {"trajectory": "periodic"}))
    paper_plant = load_plant(config_dir(), {"duration": duration, "seed": 0})
    paper_control = load_controller(config_dir(), LAW, {"trajectory": "periodic"})
    closed = Job(paper_plant, paper_control)
    urdf = Job(dataclasses.replace(paper_plant, model_urdf="two_link.urdf"),
               dataclasses.replace(paper_control, model_urdf="two_link.urdf"))
    chain = Job(dataclasses.replace(urdf.plant, model_closed_form=False),
                dataclasses.replace(urdf.controller, model_closed_form=False))
    pin_run = pinocchio_loop(urdf_path(ur5e_plant.model_urdf), ur5e_plant.dt, ur5e_plant.steps)
    quiet = dataclasses.replace(ur5e_plant, enable_disturbance=False, enable_payload=False)
    cells: dict[str, Callable[[], tuple[float, float]]] = {
        "ur5e_batch": lambda: batch_rate(ur5e), "ur5e_pinocchio": pin_run, "ur5e_plant": plant_loop(quiet),
        "paper_closed_form": lambda: batch_rate(closed), "paper_urdf": lambda: batch_rate(urdf),
        "paper_urdf_chain": lambda: batch_rate(chain)}
    rates: dict[str, list[tuple[float, float]]] = {name: [] for name in cells}
    if old is not None:
        rates.update(old_ur5e_batch=[], old_ur5e_plant=[])
    with limited_threads(1):
        for job in (ur5e, closed, urdf, chain):
            list(run_batch([dataclasses.replace(job, plant=dataclasses.replace(job.plant, duration=0.01))]))  # load
        for _ in range(repeats):
            for name, cell in cells.items():
                rates[name].append(cell())
            if old is not None:
                for name, rate in old_cells(old, duration).items():
                    rates[f"old_{name}"].append(rate)
    out: dict[str, Any] = {name: {"steps_per_cpu_s": _median([r[0] for r in rs]),
                                  "steps_per_wall_s": _median([r[1] for r in rs])} for name, rs in rates.items()}
    if old is not None:  # the medians of each repeat's own ratio, this tree over the old one
        out["old_tree"] = str(old)
        out["over_old"] = {name: {key: _median([a[i] / b[i] for a, b in zip(rates[name], rates[f"old_{name}"],
                                                                            strict=True)])
                                  for i, key in enumerate(("steps_per_cpu_s", "steps_per_wall_s"))}
                           for name in ("ur5e_batch", "ur5e_plant")}
    for key in ("steps_per_cpu_s", "steps_per_wall_s"):
        out.setdefault("ratio", {})[key] = {
            "ur5e_batch_over_pinocchio": out["ur5e_batch"][key] / out["ur5e_pinocchio"][key],
            "paper_urdf_over_closed_form": out["paper_urdf"][key] / out["paper_closed_form"][key],
            "paper_chain_over_closed_form": out["paper_urdf_chain"][key] / out["paper_closed_form"][key]}
    out.update(steps=ur5e_plant.steps, dt=ur5e_plant.dt, repeats=repeats, cpus=os.cpu_count(),
               load_average=os.getloadavg()[0])
    return out


def render(r: dict[str, Any]) -> str:
    """The table the run prints."""
    cpu, wall = r["ratio"]["steps_per_cpu_s"], r["ratio"]["steps_per_wall_s"]
    rows = [
        ("(a) UR5e, nftsmc_arbnn, batch engine (one thread)", r["ur5e_batch"], ""),
        ("    UR5e, Python loop of pin.aba, RK4, PD law", r["ur5e_pinocchio"], ""),
        ("    ratio batch / Pinocchio (target >= 5x)", None,
         f"{cpu['ur5e_batch_over_pinocchio']:>14.2f}x {wall['ur5e_batch_over_pinocchio']:>14.2f}x"),
        ("    UR5e plant alone (advance, compiled loop)", r["ur5e_plant"], ""),
        ("    us per step: batch / plant alone / 5x budget", None,
         f"{1e6 / r['ur5e_batch']['steps_per_cpu_s']:>8.2f} / {1e6 / r['ur5e_plant']['steps_per_cpu_s']:.2f} / "
         f"{1e6 / (5 * r['ur5e_pinocchio']['steps_per_cpu_s']):.2f} (CPU)"),
        ("(b) paper's arm, closed form, batch engine", r["paper_closed_form"], ""),
        ("    paper's arm, model_urdf two_link.urdf", r["paper_urdf"], ""),
        ("    ratio URDF / closed form (target >= 0.9x)", None,
         f"{cpu['paper_urdf_over_closed_form']:>14.2f}x {wall['paper_urdf_over_closed_form']:>14.2f}x"),
        ("    the same URDF, model_closed_form false (chain)", r["paper_urdf_chain"], ""),
        ("    ratio chain / closed form", None,
         f"{cpu['paper_chain_over_closed_form']:>14.2f}x {wall['paper_chain_over_closed_form']:>14.2f}x"),
    ]
    lines = [f"bench/anyarm.py: {r['steps']:,} steps of dt {r['dt']:g} s per cell, medians of {r['repeats']} "
             f"interleaved repeats, {r['cpus']} CPUs, load average {r['load_average']:.2f}",
             f"{'cell':52s} {'steps/CPU s':>15s} {'steps/wall s':>15s}"]
    for label, cell, ratio in rows:
        lines.append(f"{label:52s} {ratio}" if cell is None else
                     f"{label:52s} {cell['steps_per_cpu_s']:>15,.0f} {cell['steps_per_wall_s']:>15,.0f}")
    if "over_old" in r:
        for name, label in (("ur5e_batch", "(a) UR5e batch engine"), ("ur5e_plant", "UR5e plant alone")):
            lines.append(f"{'old tree, ' + label:52s} {r['old_' + name]['steps_per_cpu_s']:>15,.0f} "
                         f"{r['old_' + name]['steps_per_wall_s']:>15,.0f}")
            ratio = r["over_old"][name]
            lines.append(f"{'    this tree / old, median of the repeats':52s} {ratio['steps_per_cpu_s']:>14.2f}x "
                         f"{ratio['steps_per_wall_s']:>14.2f}x")
        lines.append(f"(old tree: {r['old_tree']})")
    lines.append("The Pinocchio loop is a lower bound of a Pinocchio-based simulation's cost: a PD law, no "
                 "disturbance, no model-based law; the batch cells run the whole plant and the proposed law.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--repeats", type=int, default=5, help="repeats of every cell (median)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per cell (dt 1e-4)")
    parser.add_argument("--old", type=Path, default=None, help="an older tree to time beside this one (a and plant)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.repeats < 1 or not args.duration > 0:
        parser.error("--repeats must be >= 1 and --duration > 0")
    if args.old is not None and not (args.old / "bench" / "anyarm.py").exists():
        parser.error(f"--old {args.old}: no bench/anyarm.py there (a tree of issue 18 or later)")
    result = measure(args.repeats, args.duration, args.old.resolve() if args.old else None)
    print(json.dumps(result, indent=2) if args.json else render(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
