#!/usr/bin/env python3
"""Graph and composed throughput of several source trees, measured alternately in one run.

Each round runs ``bench/graph.py --repeats 1`` of every tree in turn (the order
rotates from round to round), each with its own interpreter, so that machine noise hits
every tree alike. Every invocation also measures the bare rclpy ping-pong; the ratios are
taken to the median ping-pong of the whole run (all trees: it does not depend on the tree),
and the per-tree ping-pong median is printed beside it as a check. Each tree after the
first is also compared with the first round by round (the median of the per-round ratios).

A tree is a checkout of this repository (``git worktree add DIR COMMIT``); its interpreter
is ``DIR/.venv/bin/python`` (``make setup`` in that tree) unless ``--python`` names one.

Usage (from the repository root)::

    python bench/compare_trees.py TREE [TREE ...] [--rounds 3] [--duration 2] [--pingpong-steps 20000] [--json]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

_FIGURES = {
    "graph": re.compile(r"graph closed loop \[steps/s\]\s+([\d,]+)"),
    "pingpong": re.compile(r"bare rclpy round trips \(events, reliable\) \[1/s\]\s+([\d,]+)"),
    "composed": re.compile(r"composed \(the three nodes in one process.*?\): ([\d,]+) steps/s"),
}


@dataclass
class TreeRuns:
    """The figures one tree gave, one entry per round."""

    path: Path
    python: Path
    commit: str
    graph: list[float] = field(default_factory=list)
    composed: list[float] = field(default_factory=list)
    pingpong: list[float] = field(default_factory=list)


def commit_of(tree: Path) -> str:
    """The tree's HEAD (short), with ``+dirty`` when it has uncommitted changes to tracked files."""
    head = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(tree), "diff", "--quiet", "HEAD"], check=False).returncode != 0
    return head + ("+dirty" if dirty else "")


def run_once(tree: TreeRuns, duration: float, controller: str | None, pingpong_steps: int) -> None:
    """One ``bench/graph.py --repeats 1`` of ``tree``; its figures appended."""
    cmd = [str(tree.python), str(tree.path / "bench" / "graph.py"), "--repeats", "1",
           "--duration", f"{duration:g}", "--pingpong-steps", str(pingpong_steps)]
    if controller:
        cmd += ["--controller", controller]
    done = subprocess.run(cmd, cwd=tree.path, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"compare_trees: {tree.path}: bench/graph.py exited {done.returncode}: {tail}")
    # The text report (its --json was broken in older trees): the lines every version prints.
    figures = {}
    for key, pattern in _FIGURES.items():
        match = pattern.search(done.stdout)
        if match is None:
            raise SystemExit(f"compare_trees: {tree.path}: bench/graph.py printed no {key} figure")
        figures[key] = float(match.group(1).replace(",", ""))
    tree.graph.append(figures["graph"])
    tree.composed.append(figures["composed"])
    tree.pingpong.append(figures["pingpong"])


def paired(figures: list[float], first: list[float]) -> float:
    """The median over rounds of ``figures[r] / first[r]``: the machine's drift from round to round
    (tens of per cent here) cancels, as it does not between the trees' medians."""
    return statistics.median(a / b for a, b in zip(figures, first, strict=True))


def main(argv: list[str] | None = None) -> int:
    """Measure the trees alternately and print one table of medians."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("trees", nargs="+", type=Path, help="checkouts of this repository")
    parser.add_argument("--python", action="append", type=Path, default=[],
                        help="interpreter of each tree, in order (default TREE/.venv/bin/python)")
    parser.add_argument("--rounds", type=int, default=3, help="bench runs per tree (default 3)")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default 2)")
    parser.add_argument("--pingpong-steps", type=int, default=20_000, help="round trips per ping-pong (default 20000)")
    parser.add_argument("--controller", default=None, help="law (default: bench/graph.py's default)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.duration <= 0 or args.pingpong_steps < 1:
        parser.error("--rounds and --pingpong-steps must be >= 1 and --duration > 0")
    if args.python and len(args.python) != len(args.trees):
        parser.error(f"--python given {len(args.python)} times for {len(args.trees)} trees (give it for each or none)")
    trees = []
    for i, given in enumerate(args.trees):
        path = given.resolve()
        python = args.python[i] if args.python else path / ".venv" / "bin" / "python"
        if not (path / "bench" / "graph.py").is_file():
            parser.error(f"{path}: no bench/graph.py (not a checkout of this repository)")
        if not python.exists():
            parser.error(f"{python}: no such interpreter (run `make setup` in {path}, or give --python)")
        trees.append(TreeRuns(path, python, commit_of(path)))
    for r in range(args.rounds):
        for k in range(len(trees)):
            tree = trees[(r + k) % len(trees)]
            run_once(tree, args.duration, args.controller, args.pingpong_steps)
            print(f"round {r + 1} {tree.commit}: graph {tree.graph[-1]:,.0f} composed {tree.composed[-1]:,.0f} "
                  f"ping-pong {tree.pingpong[-1]:,.0f} steps/s", file=sys.stderr, flush=True)
    pingpong = statistics.median(x for t in trees for x in t.pingpong)
    rows = [{
        "tree": str(t.path), "commit": t.commit,
        "composed": statistics.median(t.composed), "graph": statistics.median(t.graph),
        "pingpong": statistics.median(t.pingpong),
        "composed_ratio": statistics.median(t.composed) / pingpong,
        "graph_ratio": statistics.median(t.graph) / pingpong,
        "runs": {"composed": t.composed, "graph": t.graph, "pingpong": t.pingpong},
        "paired": {"composed": paired(t.composed, trees[0].composed), "graph": paired(t.graph, trees[0].graph)},
    } for t in trees]
    if args.json:
        print(json.dumps({"rounds": args.rounds, "duration_s": args.duration, "pingpong_median": pingpong,
                          "trees": rows}))
        return 0
    print(f"{args.rounds} rounds of {args.duration:g} s sim per tree, alternating; medians [steps/s]; "
          f"ratios to the run's ping-pong median {pingpong:,.0f}")
    print(f"| {'commit':<14} | {'composed':>9} | {'ratio':>5} | {'graph':>7} | {'ratio':>5} | "
          f"{'ping-pong (own)':>15} | tree")
    print(f"|{'-' * 16}|{'-' * 11}|{'-' * 7}|{'-' * 9}|{'-' * 7}|{'-' * 17}|-----")
    for row in rows:
        print(f"| {row['commit']:<14} | {row['composed']:>9,.0f} | {row['composed_ratio']:>5.2f} | "
              f"{row['graph']:>7,.0f} | {row['graph_ratio']:>5.2f} | {row['pingpong']:>15,.0f} | {row['tree']}")
    for row in rows[1:]:
        print(f"{row['commit']} / {rows[0]['commit']}, median of the rounds' ratios (each round's runs are "
              f"minutes apart at most): composed {row['paired']['composed']:.2f}, graph {row['paired']['graph']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
