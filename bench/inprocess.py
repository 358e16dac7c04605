#!/usr/bin/env python3
"""In-process engine throughput: control steps per second per controller, and the split.

For each controller, a full run (10 s simulated = 100 000 steps by default, periodic
reference, the shipped config/) through :func:`arm_controller.engines.inprocess.run_inprocess`,
repeated; the median of the repeats is printed. ``run_inprocess`` times its loop only
(``RunResult.wall_s``), not the conversion to arrays afterwards.

Then, for one controller (the proposed one by default), the loop is split:

* plant only: a fresh :class:`~arm_sim.plant.ArmPlant` replaying the recorded commands;
* controller only: a fresh controller replaying the recorded positions and references;
* the rest (reference sampling, recording, weight norm) is what the engine adds.

With ``--old TREE`` (repeatable) the split controller is also measured in each tree,
this one included, side by side: ``--rounds`` rounds, each running one full run per tree
in a process of the tree's own interpreter (``TREE/.venv/bin/python``; a 10 ms run
first loads any compiled code), the order rotating from round to round; the medians and
the ratio of this tree to each other one are printed.

Usage (from the repository root)::

    python bench/inprocess.py [--duration 10] [--repeats 3] [--controllers pid,...] [--json]
    python bench/inprocess.py --old /path/to/old/tree [--rounds 5] [--split nftsmc_arbnn]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from arm_controller.controllers.config import ControllerConfig
from arm_controller.controllers.registry import controller_types, make_controller
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.paths import config_dir
from arm_controller.trajectories import ReferenceSample
from arm_sim.plant import ArmPlant, PlantConfig


def engine_rate(plant: PlantConfig, controller: ControllerConfig, repeats: int) -> tuple[float, list[float]]:
    """Median steps/s of ``repeats`` full runs, and every repeat's figure."""
    rates = []
    for _ in range(repeats):
        result = run_inprocess(plant, controller)
        rates.append(result.steps / result.wall_s)
    return statistics.median(rates), rates


def split_rates(plant: PlantConfig, controller: ControllerConfig, repeats: int) -> dict[str, float]:
    """Median steps/s of the plant alone and of the controller alone, replaying one run."""
    result = run_inprocess(plant, controller)
    efforts = [(float(a), float(b)) for a, b in result["effort"]]
    positions = [(float(a), float(b)) for a, b in result["position"]]
    refs = [
        ReferenceSample((float(p[0]), float(p[1])), (float(v[0]), float(v[1])), (float(a[0]), float(a[1])))
        for p, v, a in zip(result["reference_position"], result["reference_velocity"],
                           result["reference_acceleration"], strict=True)
    ]
    dt_ns = plant.dt_ns
    steps = len(efforts)
    plant_rates, controller_rates = [], []
    for _ in range(repeats):
        arm = ArmPlant(start_on_reference(plant, controller.trajectory))
        step = arm.step
        started = time.perf_counter()
        for u in efforts:
            step(u)
        plant_rates.append(steps / (time.perf_counter() - started))

        law = make_controller(controller)
        control = law.step
        started = time.perf_counter()
        for k in range(steps):
            control(k * dt_ns, positions[k], refs[k])
        controller_rates.append(steps / (time.perf_counter() - started))
    return {
        "plant": statistics.median(plant_rates),
        "controller": statistics.median(controller_rates),
        "engine": steps / result.wall_s,
    }


# One tree's measurement, run by that tree's interpreter: steps/s of one full run.
TREE_CODE = """
import json, sys
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
law, duration, trajectory = sys.argv[1], float(sys.argv[2]), sys.argv[3]
control = load_controller(config_dir(), law, {"trajectory": trajectory})
run_inprocess(load_plant(config_dir(), {"duration": 0.01}), control)  # loads compiled code, where there is some
result = run_inprocess(load_plant(config_dir(), {"duration": duration}), control)
print(json.dumps(result.steps / result.wall_s))
"""


def tree_rate(tree: Path, law: str, duration: float, trajectory: str) -> float:
    """Steps/s of one in-process run of ``law`` in ``tree`` (a process of its own interpreter)."""
    python = tree / ".venv" / "bin" / "python"
    done = subprocess.run([str(python), "-c", TREE_CODE, law, f"{duration:g}", trajectory], cwd=tree,
                          capture_output=True, text=True, check=False, timeout=3600,
                          env={**os.environ, "PYTHONPATH": str(tree)})
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench/inprocess.py: {tree}: {tail}")
    return float(json.loads(done.stdout.strip().splitlines()[-1]))


def commit_of(tree: Path) -> str:
    """The tree's HEAD (short), ``+dirty`` with uncommitted changes to tracked files."""
    head = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(tree), "diff", "--quiet", "HEAD"], check=False).returncode != 0
    return head + ("+dirty" if dirty else "")


def compare_trees(old: Sequence[Path], law: str, duration: float, trajectory: str, rounds: int,
                  as_json: bool) -> int:
    """The law's in-process steps/s in each tree, rounds alternating; medians and ratios."""
    trees = [*(p.resolve() for p in old), Path(__file__).resolve().parents[1]]
    for tree in trees:
        if not (tree / ".venv" / "bin" / "python").exists():
            raise SystemExit(f"bench/inprocess.py: {tree}: no .venv/bin/python (run `make setup` there)")
    rates: list[list[float]] = [[] for _ in trees]
    load = os.getloadavg()[0]
    for r in range(rounds):
        for k in range(len(trees)):
            i = (r + k) % len(trees)
            rates[i].append(tree_rate(trees[i], law, duration, trajectory))
            print(f"round {r + 1} {trees[i]}: {rates[i][-1]:,.0f} steps/s", file=sys.stderr, flush=True)
    medians = [statistics.median(v) for v in rates]
    rows = [{"tree": str(t), "commit": commit_of(t), "steps_per_s": m, "rounds": v}
            for t, m, v in zip(trees, medians, rates, strict=True)]
    load_after = os.getloadavg()[0]
    if as_json:
        print(json.dumps({"law": law, "duration_s": duration, "trajectory": trajectory, "rounds": rounds,
                          "load_average": [load, load_after], "trees": rows}, indent=2))
        return 0
    print(f"bench/inprocess.py: {law} on {trajectory}, {duration:g} s runs in process, medians of {rounds} rounds "
          f"(trees alternating), load average {load:.2f} -> {load_after:.2f}")
    for row in rows:
        ratio = medians[-1] / row["steps_per_s"]
        runs = ", ".join(f"{v:,.0f}" for v in row["rounds"])
        print(f"  {row['commit']:<14} {row['steps_per_s']:>10,.0f} steps/s (rounds: {runs}); "
              f"this tree / it = {ratio:.2f}x  {row['tree']}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per controller; the median is shown (default 3)")
    parser.add_argument("--controllers", default=",".join(controller_types()), help="comma list (default: all)")
    parser.add_argument("--trajectory", default="periodic", help="reference (default periodic)")
    parser.add_argument("--split", default="nftsmc_arbnn", help="controller to split plant/controller for")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.add_argument("--old", type=Path, action="append", default=[],
                        help="an older checkout (with its .venv): compare the split controller, trees alternating")
    parser.add_argument("--rounds", type=int, default=5, help="with --old: rounds (default 5)")
    args = parser.parse_args(argv)
    if args.old:
        if args.rounds < 1:
            parser.error("--rounds must be >= 1")
        return compare_trees(args.old, args.split, args.duration, args.trajectory, args.rounds, args.json)

    directory = config_dir()
    plant = load_plant(directory, {"duration": args.duration})
    names = [n for n in args.controllers.split(",") if n]
    out: dict[str, object] = {"duration_s": args.duration, "steps": plant.steps, "repeats": args.repeats,
                              "trajectory": args.trajectory, "python": sys.version.split()[0], "engine": {}}
    engine: dict[str, dict[str, object]] = {}
    for name in names:
        cfg = load_controller(directory, name, {"trajectory": args.trajectory})
        median, rates = engine_rate(plant, cfg, args.repeats)
        engine[name] = {"steps_per_s": median, "repeats": rates}
        if not args.json:
            runs = ", ".join(f"{r:,.0f}" for r in rates)
            print(f"{name:13s} {median:10,.0f} steps/s  (median of {args.repeats}: {runs}; "
                  f"{plant.steps / median:.2f} s per {args.duration:g} s run)", flush=True)
    out["engine"] = engine

    cfg = load_controller(directory, args.split, {"trajectory": args.trajectory})
    split = split_rates(plant, cfg, args.repeats)
    out["split"] = {"controller": args.split, **split}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    per_step = {k: 1e6 / v for k, v in split.items()}
    rest = per_step["engine"] - per_step["plant"] - per_step["controller"]
    print(f"split ({args.split}): plant only {split['plant']:,.0f} steps/s ({per_step['plant']:.1f} us/step), "
          f"controller only {split['controller']:,.0f} steps/s ({per_step['controller']:.1f} us/step), "
          f"engine {split['engine']:,.0f} steps/s ({per_step['engine']:.1f} us/step; "
          f"{rest:.1f} us/step reference + recording)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
