#!/usr/bin/env python3
"""The cost of a law's state as many arrays: numba's reference counts per call.

numba increments the reference count of every array a compiled function is given (an
atomic ``lock`` instruction) and decrements it when the array's variable dies; its
pruning pass removes a pair only when nothing between them may decrement (a call, a
branch where another variable dies). A step that unpacks a state tuple of many arrays
pays about two atomic operations per array per call. This script times one toy step,
the same arithmetic on a state of ten 1-D arrays and on one 10 x 2 array (plus an
integer array), called from a compiled loop, as a call and inlined
(``forceinline=True``). CPU ns per step, median of ``--repeats``:

    python bench/refcounts.py [--steps 2000000] [--repeats 5]

(docs/benchmarks.md, issue 17: the batch loop's time goes to these atomics.)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numba
import numpy as np


def loops(inline: bool) -> tuple[Callable[[int], float], Callable[[int], float]]:
    """The two compiled loops (ten arrays, two arrays) around a step compiled with ``forceinline=inline``."""

    @numba.njit(forceinline=inline)
    def step_ten(state: Any, q: np.ndarray, out: np.ndarray) -> float:
        a0, a1, a2, a3, a4, a5, a6, a7, a8, a9 = state
        if q[0] > 0.5:
            for j in range(2):
                a0[j] += q[j]
                a1[j] += a0[j]
                a2[j] += a1[j]
                a3[j] += a2[j]
                a4[j] += a3[j]
        else:
            for j in range(2):
                a5[j] += q[j]
                a6[j] += a5[j]
                a7[j] += a6[j]
                a8[j] += a7[j]
                a9[j] += a8[j]
        out[0] = a4[0] + a9[1]
        return float(out[0])

    @numba.njit(forceinline=inline)
    def step_two(state: Any, q: np.ndarray, out: np.ndarray) -> float:
        f, _ = state
        first = 0 if q[0] > 0.5 else 5
        for j in range(2):
            f[first, j] += q[j]
            for i in range(first + 1, first + 5):
                f[i, j] += f[i - 1, j]
        out[0] = f[4, 0] + f[9, 1]
        return float(out[0])

    @numba.njit
    def ten(steps: int) -> float:
        z = np.zeros
        state = (z(2), z(2), z(2), z(2), z(2), z(2), z(2), z(2), z(2), z(2))
        q, out, total = np.zeros(2), np.zeros(1), 0.0
        for k in range(steps):
            q[0] = (k % 3) * 0.3
            total += step_ten(state, q, out)
        return total

    @numba.njit
    def two(steps: int) -> float:
        state = (np.zeros((10, 2)), np.zeros(2, dtype=np.int64))
        q, out, total = np.zeros(2), np.zeros(1), 0.0
        for k in range(steps):
            q[0] = (k % 3) * 0.3
            total += step_two(state, q, out)
        return total

    return ten, two


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--steps", type=int, default=2_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error("--steps and --repeats must be >= 1")
    for inline in (False, True):
        for name, loop in zip(("ten 1-D arrays", "one 10 x 2 array"), loops(inline), strict=True):
            loop(10)  # compiles
            spent = []
            for _ in range(args.repeats):
                cpu = time.process_time()
                loop(args.steps)
                spent.append(time.process_time() - cpu)
            ns = statistics.median(spent) / args.steps * 1e9
            print(f"{'inlined' if inline else 'called':8s} state of {name:17s} {ns:6.1f} CPU ns per step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
