#!/usr/bin/env python3
"""First compile of every kernel with an empty cache, and the same with the cache warm.

For each tree (this one, and ``--old`` trees side by side, e.g. a checkout of main), a
fresh Python process with an empty ``NUMBA_CACHE_DIR`` runs each paper law for 10 ms in
process and on the batch engine (what compiles every law, the plant and the loop), then
a second process does the same with the cache filled (each tree with its own
``.venv/bin/python`` where it has one, else this interpreter). Prints wall seconds per tree, and
the CPU seconds of each process (user + system; less sensitive to other load than the
wall time on a shared machine):

    python bench/compile.py --old /path/to/old/tree [--repeats 1]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CODE = """
from arm_controller.engines.batch import Job, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir as d
plant = load_plant(d(), {'duration': 0.01})
jobs = [Job(plant, load_controller(d(), law, {})) for law in ('pid', 'nftsmc', 'nftsmc_tde', 'nftsmc_arbnn')]
for job in jobs:
    run_inprocess(job.plant, job.controller)
list(run_batch(jobs))
"""


def _python(tree: Path) -> str:
    """The tree's own interpreter (``TREE/.venv/bin/python``: its entry points name its laws), else this one."""
    venv = tree / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def _run(tree: Path, cache: Path) -> tuple[float, float]:
    """Wall and CPU seconds of one process."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run([_python(tree), "-c", CODE], check=True, env=env, cwd=tree, timeout=3600)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime


def main() -> None:
    """Time the trees (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, action="append", default=[], help="another tree to time beside this one")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    trees = [*args.old, Path(__file__).resolve().parents[1]]
    print(f"load average {os.getloadavg()[0]:.2f}", flush=True)
    for tree in trees:
        cold, warm = [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as cache:
                cold.append(_run(tree, Path(cache)))
                warm.append(_run(tree, Path(cache)))
        print(f"{tree}: empty cache {statistics.median(w for w, _ in cold):.1f} s "
              f"({statistics.median(c for _, c in cold):.1f} CPU s), warm cache "
              f"{statistics.median(w for w, _ in warm):.1f} s ({statistics.median(c for _, c in warm):.1f} CPU s) "
              f"(process start to end, 4 laws in process and in batch)", flush=True)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
