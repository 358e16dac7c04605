"""Samples of every law on every trajectory, saved from one tree and checked from another.

    python -m bench.parity --save /tmp/main-samples.npz     # in the old tree (e.g. main)
    python -m bench.parity --check /tmp/main-samples.npz    # in the new tree

Each run is ``--duration`` seconds (10 by default) in the in-process engine at the paper's
seed, on the arm of ``--config-dir`` (default the paper's; ``config/arms/ur5e`` for the UR5e:
its trajectories per joint). An old tree without this option runs this file with its own
packages: ``cd OLD && PYTHONPATH=OLD python NEW/bench/parity.py --save ...``. Every sample of
every signal, and the NN weight norm, must lie within ``--rtol``
(1e-12) relative of the saved one (absolute below 1e-300); the check prints the largest
relative difference per run and exits 1 when one is over.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from arm_controller.controllers import registry
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_controller.trajectories import TRAJECTORIES

PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")


def _runs(duration: float, directory: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    plant = load_plant(directory, {"duration": duration})
    for law in PAPER_LAWS:
        if law not in registry.controller_types():
            continue
        for trajectory in TRAJECTORIES:
            result = run_inprocess(plant, load_controller(directory, law, {"trajectory": trajectory}))
            for name, values in result.signals.items():
                out[f"{law}/{trajectory}/{name}"] = np.asarray(values, dtype=float)
            out[f"{law}/{trajectory}/nn_weight_norm"] = result.nn_weight_norm
            print(f"{law}/{trajectory}: {result.steps} steps in {result.wall_s:.1f} s", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    """Save or check the samples (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", metavar="NPZ")
    group.add_argument("--check", metavar="NPZ")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--rtol", type=float, default=1e-12)
    parser.add_argument("--config-dir", type=Path, default=None, help="the arm's configs (default: the paper's)")
    args = parser.parse_args(argv)
    runs = _runs(args.duration, (args.config_dir or config_dir()).resolve())
    if args.save:
        np.savez(args.save, **runs)
        print(f"saved {len(runs)} arrays to {args.save}")
        return 0
    saved = np.load(args.check)
    worst: dict[str, float] = {}
    bad = [key for key in saved.files if key not in runs]
    for key in saved.files:
        if key not in runs:
            continue
        a, b = saved[key], runs[key]
        if a.shape != b.shape:
            bad.append(key)
            continue
        scale = np.maximum(np.abs(a), 1e-300)
        rel = float(np.max(np.abs(a - b) / scale)) if a.size else 0.0
        run = key.rsplit("/", 1)[0]
        worst[run] = max(worst.get(run, 0.0), rel)
        if not rel <= args.rtol:
            bad.append(key)
    for run, rel in worst.items():
        print(f"{run}: max relative difference {rel:.3g}")
    if bad:
        print(f"over {args.rtol:g} or missing: {', '.join(bad)}")
        return 1
    print(f"all {len(saved.files)} arrays within {args.rtol:g} relative")
    return 0


if __name__ == "__main__":
    sys.exit(main())
