#!/usr/bin/env python3
"""Node start-up: process start to the node's "ready" line, this tree beside older ones.

For each tree (``--old TREE``, repeatable, and this one), each node is started the way
``ros2 run arm_controller <executable>`` starts it (``TREE/.venv/lib/arm_controller/<exe>``,
the venv's re-exec included), on a ROS domain of its own (:class:`DomainLease`), and
timed from just before the process starts to the line its logger prints when it is
ready (the controller: ``controller '<law>' ready``; the plant: ``plant ready``); then it
is stopped (SIGINT to its process group).

Every tree gets an empty ``NUMBA_CACHE_DIR`` of its own: the first start of each node
fills it (the **cold** figure: what compiles once per machine and source change), the
``--repeats`` starts after it load the cache (the **warm** figures, the trees alternating
from round to round; medians). A third figure per tree, **first step**, is a Python
process that runs the proposed law in process for two steps (``run_inprocess``), warm
cache, start to exit: it includes what a node loads only at its first sample (a compiled
function's cache is loaded at its first call), which the "ready" line does not.

Usage (from the repository root)::

    python bench/startup.py --old /path/to/old/tree [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.processes import ManagedProcess

NODES = {
    "controller": ("nftsmc_arbnn", re.compile(r"controller '\w+' ready")),
    "plant": ("plant", re.compile(r"plant ready")),
}
READY_TIMEOUT = 600.0  # s: a cold start compiles, on a loaded machine
FIRST_STEP = ("from arm_controller.engines.experiment import load_controller, load_plant\n"
              "from arm_controller.engines.inprocess import run_inprocess\n"
              "from arm_controller.paths import config_dir as d\n"
              "run_inprocess(load_plant(d(), {'duration': 2e-4}), load_controller(d(), 'nftsmc_arbnn', {}))\n")


@dataclass
class Tree:
    """A checkout, its interpreter and cache, and its figures."""

    path: Path
    commit: str
    cache: Path
    cold: dict[str, float] = field(default_factory=dict)
    warm: dict[str, list[float]] = field(default_factory=dict)

    @property
    def python(self) -> Path:
        """The tree's interpreter."""
        return self.path / ".venv" / "bin" / "python"

    def env(self, lease: DomainLease) -> dict[str, str]:
        """The node's environment: the lease's domain, this tree's cache, unbuffered logs."""
        return {**lease.env(), "NUMBA_CACHE_DIR": str(self.cache), "PYTHONUNBUFFERED": "1",
                "RCUTILS_LOGGING_BUFFERED_STREAM": "0", "PYTHONPATH": str(self.path)}


def commit_of(tree: Path) -> str:
    """The tree's HEAD (short), ``+dirty`` with uncommitted changes to tracked files."""
    head = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(tree), "diff", "--quiet", "HEAD"], check=False).returncode != 0
    return head + ("+dirty" if dirty else "")


def _lines(stream: IO[bytes], into: queue.Queue[str | None]) -> None:
    try:
        for raw in iter(stream.readline, b""):
            into.put(raw.decode(errors="replace"))
    except (ValueError, OSError):  # the pipe closed by ManagedProcess.stop while reading
        pass
    into.put(None)


def start_to_ready(tree: Tree, node: str) -> float:
    """Seconds from process start to ``node``'s ready line (SystemExit when it never comes)."""
    executable, ready = NODES[node]
    exe = tree.path / ".venv" / "lib" / "arm_controller" / executable
    if not exe.exists():
        raise SystemExit(f"bench/startup.py: {exe}: no such executable (run `make setup` in {tree.path})")
    seen: list[str] = []
    with DomainLease() as lease:
        started = time.perf_counter()
        with ManagedProcess([str(exe)], env=tree.env(lease), cwd=tree.path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, pass_fds=(lease.lock_fd,), name=node) as proc:
            lines: queue.Queue[str | None] = queue.Queue()
            stream = proc.popen.stdout
            assert stream is not None
            reader = threading.Thread(target=_lines, args=(stream, lines), daemon=True)
            reader.start()
            deadline = started + READY_TIMEOUT
            while True:
                try:
                    line = lines.get(timeout=max(0.0, deadline - time.perf_counter()))
                except queue.Empty:
                    line = None
                if line is None:
                    tail = " | ".join(s.strip() for s in seen[-3:])
                    raise SystemExit(f"bench/startup.py: {tree.path} {node}: no ready line ({tail or 'no output'})")
                seen.append(line)
                if ready.search(line):
                    elapsed = time.perf_counter() - started
                    break
            proc.stop()
            reader.join(timeout=5.0)
    return elapsed


def first_step(tree: Tree) -> float:
    """Seconds of a process that runs the proposed law two steps in process (start to exit)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tree.cache), "PYTHONPATH": str(tree.path)}
    started = time.perf_counter()
    done = subprocess.run([str(tree.python), "-c", FIRST_STEP], cwd=tree.path, env=env, capture_output=True,
                          text=True, check=False, timeout=READY_TIMEOUT)
    elapsed = time.perf_counter() - started
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench/startup.py: {tree.path}: the first-step process failed: {tail}")
    return elapsed


def measure(paths: Sequence[Path], repeats: int, cache_root: Path) -> list[Tree]:
    """Cold starts, then ``repeats`` rounds of warm starts, the trees' order rotating."""
    trees = [Tree(p, commit_of(p), cache_root / f"tree{i}") for i, p in enumerate(paths)]
    steps = [*NODES, "first step"]
    for tree in trees:
        tree.cache.mkdir()
        for node in steps:
            tree.cold[node] = start_to_ready(tree, node) if node in NODES else first_step(tree)
            tree.warm[node] = []
        print(f"cold {tree.commit}: " + ", ".join(f"{n} {s:.2f} s" for n, s in tree.cold.items()), file=sys.stderr,
              flush=True)
    for r in range(repeats):
        for k in range(len(trees)):
            tree = trees[(r + k) % len(trees)]
            for node in steps:
                tree.warm[node].append(start_to_ready(tree, node) if node in NODES else first_step(tree))
            print(f"round {r + 1} {tree.commit}: " + ", ".join(f"{n} {v[-1]:.2f} s" for n, v in tree.warm.items()),
                  file=sys.stderr, flush=True)
    return trees


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--old", type=Path, action="append", default=[], help="an older checkout (with its .venv)")
    parser.add_argument("--repeats", type=int, default=5, help="warm starts per node and tree (default 5)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    paths = [p.resolve() for p in args.old] + [Path(__file__).resolve().parents[1]]
    for path in paths:
        if not (path / ".venv" / "bin" / "python").exists():
            parser.error(f"{path}: no .venv/bin/python (run `make setup` there)")
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="arm-bench-startup-") as cache_root:
        trees = measure(paths, args.repeats, Path(cache_root))
    rows: list[dict[str, Any]] = [{
        "tree": str(t.path), "commit": t.commit, "cold_s": t.cold,
        "warm_median_s": {n: statistics.median(v) for n, v in t.warm.items()}, "warm_s": t.warm} for t in trees]
    load_after = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"repeats": args.repeats, "load_average": [load, load_after], "trees": rows}, indent=2))
        return 0
    print(f"bench/startup.py: process start to the ready line [s]; warm: medians of {args.repeats}, trees alternating; "
          f"load average {load:.2f} -> {load_after:.2f}")
    print(f"| {'commit':<14} | {'what':<22} | {'cold cache':>10} | {'warm cache':>10} | warm range")
    print(f"|{'-' * 16}|{'-' * 24}|{'-' * 12}|{'-' * 12}|-----------")
    labels = {"controller": "controller nftsmc_arbnn", "plant": "plant (lockstep)", "first step": "in process, 2 steps"}
    for row in rows:
        for node, label in labels.items():
            warm = row["warm_s"][node]
            print(f"| {row['commit']:<14} | {label:<22} | {row['cold_s'][node]:>10.2f} | "
                  f"{row['warm_median_s'][node]:>10.2f} | {min(warm):.2f}-{max(warm):.2f}")
    if len(rows) > 1:
        new = rows[-1]["warm_median_s"]
        for row in rows[:-1]:
            old = row["warm_median_s"]
            print(f"this tree - {row['commit']} (warm medians): " + ", ".join(
                f"{labels[n]} {new[n] - old[n]:+.2f} s" for n in labels) + " (target <= +1 s for the nodes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
