"""``arm-study``: how robust are the paper's claims? Monte Carlo, ablations, pick and place.

Runs, on the batch engine (``--engine batch``, the default: compiled, every core; a law
without a compiled kernel in process) or the in-process engine in parallel worker
processes (``--engine inprocess``; the same numbers, about 50 times slower per core):

- **Monte Carlo**: the four controllers x two trajectories of Tables 2 and 3 over
  ``--seeds`` noise seeds (0, 1, ...); every cell as mean and 95 % Student-t interval.
- **Ablations** of the proposed controller (same seeds, paired): NN off
  (``enable_nn: false``), varpi = 0, the switching gains (delta, rho, varphi) scaled by
  0.25, 0.5, 1, 2, the TDE delay L in {1, 2, 5, 10} samples (NFTSMC+TDE alongside), the
  payload scaled by 0, 1, 2, 5 (NFTSMC+TDE alongside).
- **Pick and place** after the paper's Fig. 2: the ``pick_and_place`` reference
  (minimum-jerk moves between two poses) with the payload switched on at grasp and off
  at release (plant ``payload_mode: switched``).
- **Graph spot check**: short cells through the ROS graph (``run_graph``) compared
  sample by sample with the in-process engine.

This module is the command line: options, up-front checks, the run, the report files.
The plan is :mod:`arm_controller.study.plan`, the runs :mod:`arm_controller.study.execute`,
their outcome :mod:`arm_controller.study.results`, the report text
:mod:`arm_controller.study.report` and its figures :mod:`arm_controller.study.figures`.

It writes ``<out>/results.md`` (generated; the command that made it at the top),
``<out>/results.json`` (every run's numbers) and ``<out>/figures/``; without ``--out``,
``<out>`` is a new ``runs/study-<date-time>/`` (made exclusively, as ``arm-experiment``'s
run directories), so a run from the clone never overwrites the committed ``docs/``
(regenerating them is an explicit ``--out docs``). ``--quick`` is a
smoke run for CI (2 seeds, 0.2 s, one graph cell of 0.05 s). Exit status: 0, 1 when a run
failed (one line each: a law that raised, its traceback in ``<out>/logs/``, or a state
that diverged; the other runs are in the report) or the graph spot check failed or
disagreed, 2 on bad input or a bad environment (an --out that
cannot be written, a study too short to score or too big for the memory or disk at hand,
all refused before any run; a closed stdout), 128 + N on signal N. A dask cluster lost
mid-study (its scheduler gone, or no worker for ``--worker-timeout`` seconds) is one line
and exit 1; the runs that finished are written, the report marked incomplete.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from arm_controller import paths
from arm_controller.cli.common import (
    LawListingParser,
    add_arm_option,
    check_arm_files,
    guard,
    require_stdout,
    skipped_note,
)
from arm_controller.controllers import registry
from arm_controller.engines import budget
from arm_controller.engines.pool import WORKER_TIMEOUT_S, check_scheduler, check_worker_timeout
from arm_controller.errors import describe_os_error
from arm_controller.study.execute import StudyIncomplete, execute, graph_spot_check
from arm_controller.study.plan import GRAPH_CELLS, Settings, check_budget, plan
from arm_controller.study.report import render
from arm_controller.study.results import GraphCheck, Runs, TaskResult, dump_results
from arm_controller.wire import EXIT_BAD_INPUT, EXIT_CHECK_FAILED, EXIT_RUN_FAILED
from arm_sim.params import ConfigError

PROG = "arm-study"
ENGINES = ("batch", "inprocess")
RUNS = Path("runs")  # without --out: a new runs/study-<date-time>/ (new_output)


def provenance() -> dict[str, str]:
    """git commit (and whether the tree had changes) of the code that ran, when known."""
    root = Path(__file__).resolve().parents[2]
    out = {"commit": "unknown", "dirty": ""}
    try:
        out["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                                       text=True, check=True, timeout=10).stdout.strip()
        # Changed or new (untracked) files of the code and its configuration count.
        status = subprocess.run(["git", "status", "--porcelain", "--", "arm_controller", "arm_sim", "config"],
                                cwd=root, capture_output=True, text=True, check=True, timeout=10).stdout
        out["dirty"] = "with uncommitted changes" if status.strip() else ""
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-study``."""
    parser = LawListingParser(prog=PROG, description=(__doc__ or "").split("\n")[0].split(": ", 1)[-1])
    parser.add_argument("--seeds", type=int, default=None, help="noise seeds 0..N-1 (default 20; >= 2)")
    parser.add_argument("--duration", type=float, default=None, help="seconds per run (default 10)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: a new runs/study-<date-time>/; --out docs regenerates "
                             "the committed docs/results.md)")
    parser.add_argument("--engine", default="batch", help="batch (default) or inprocess (worker processes)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="threads of the batch engine, or worker processes (default: the CPU count)")
    parser.add_argument("--graph-cells", type=int, default=None, help="cells of the graph spot check (0-2)")
    parser.add_argument("--graph-duration", type=float, default=None, help="seconds per graph cell (default 0.5)")
    parser.add_argument("--controllers", default=None,
                        help="comma list of installed control laws compared in the Monte Carlo and pick-and-place "
                             "groups (default: all of them that load)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the in-process runs on the workers of an existing dask cluster "
                             "(e.g. tcp://host:8786) instead of --jobs local processes")
    parser.add_argument("--worker-timeout", type=float, default=WORKER_TIMEOUT_S, metavar="SECONDS",
                        help="with --scheduler: give up when the cluster has had no worker this long "
                             f"(default {WORKER_TIMEOUT_S:g})")
    parser.add_argument("--quick", action="store_true", help="smoke run: 2 seeds, 0.2 s, 1 graph cell of 0.05 s")
    add_arm_option(parser)
    return parser


def settings_from(args: argparse.Namespace) -> Settings:
    """Validated Settings from the parsed command line (ConfigError otherwise)."""
    quick = bool(args.quick)
    seeds = args.seeds if args.seeds is not None else (2 if quick else 20)
    duration = args.duration if args.duration is not None else (0.2 if quick else 10.0)
    cells = args.graph_cells if args.graph_cells is not None else (1 if quick else 2)
    graph_duration = args.graph_duration if args.graph_duration is not None else (0.05 if quick else 0.5)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if seeds < 2:
        raise ConfigError("--seeds", f"got {seeds}; expected an integer >= 2 (an interval needs two seeds)")
    if not (duration > 0 and math.isfinite(duration)):
        raise ConfigError("--duration", f"got {duration!r}; expected a number of seconds > 0")
    if not 0 <= cells <= len(GRAPH_CELLS):
        raise ConfigError("--graph-cells", f"got {cells}; expected 0..{len(GRAPH_CELLS)}")
    if not (graph_duration > 0 and math.isfinite(graph_duration)):
        raise ConfigError("--graph-duration", f"got {graph_duration!r}; expected a number of seconds > 0")
    if jobs < 1:
        raise ConfigError("--jobs", f"got {jobs}; expected an integer >= 1")
    if args.engine not in ENGINES:
        raise ConfigError("--engine", f"got {args.engine!r}; expected one of {', '.join(ENGINES)}")
    installed = registry.controller_types()  # those that load; skipped_note names the others
    controllers = installed
    if args.controllers is not None:
        controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        for c in controllers:
            registry.get(c, "--controllers")
        if not controllers or len(set(controllers)) != len(controllers):
            raise ConfigError("--controllers", f"got {args.controllers!r}; expected a comma list of distinct "
                                               f"names among {', '.join(registry.listing())}")
    scheduler = check_scheduler(args.scheduler) if args.scheduler is not None else None
    out = args.out if args.out is not None else RUNS
    # The arm (docs/arms.md): checked against the parameter files; the graph cells' plant gets it.
    arm = check_arm_files(args.arm, Settings().config, controllers)
    return Settings(seeds=seeds, duration=duration, out=out, jobs=jobs, graph_cells=cells,
                    graph_duration=graph_duration, quick=quick, controllers=controllers, engine=args.engine,
                    scheduler=scheduler, worker_timeout=check_worker_timeout(args.worker_timeout), arm=arm)


def new_output(args: argparse.Namespace, settings: Settings) -> Settings:
    """``settings`` with the directory the results go to: ``--out`` (created if missing), else
    a new ``runs/study-<date-time>`` made exclusively (``-2``, ``-3``... when taken)."""
    if args.out is not None:
        return settings
    try:
        out = paths.new_run_dir(RUNS, "study-" + datetime.now().strftime("%Y%m%d-%H%M%S"))
    except OSError as exc:
        raise ConfigError("--out", f"{RUNS}: cannot make the results' directory there "
                                   f"({describe_os_error(exc)})") from None
    return dataclasses.replace(settings, out=out)


def check_output(out: Path) -> None:
    """Refuse an --out that is a file, lies under one or cannot be written (before any run)."""
    try:
        paths.check_writable(out)
    except OSError as exc:
        raise ConfigError("--out", f"{out}: cannot write the results there ({exc.strerror or exc})") from None


def _progress(done: int, total: int, elapsed: float) -> None:
    step = max(1, total // 20)
    if done == total or done % step == 0:
        left = elapsed / done * (total - done)
        print(f"{PROG}: {done}/{total} runs, {elapsed / 60:.1f} min, ~{left / 60:.1f} min left",
              file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """The study; one line and exit 2 on bad input or a bad environment (cli.guard)."""
    return guard(PROG, lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    arguments = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(arguments)
    try:
        require_stdout()
        skipped_note(PROG, args.controllers)
        settings = settings_from(args)
        check_output(settings.out)
        check_budget(settings, budget.memory_available(), budget.disk_free(Path(tempfile.gettempdir())))
        tasks = plan(settings)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    command = shlex.join([PROG, *arguments])
    started = time.perf_counter()
    jobs = min(settings.jobs, len(tasks))
    if settings.scheduler:
        where = f"in process on the dask cluster at {settings.scheduler}"
    else:
        where = f"on the {settings.engine} engine, " + (f"{jobs} thread(s)" if settings.engine == "batch" else
                                                        f"{jobs} process(es)")
    print(f"{PROG}: {len(tasks)} runs of {settings.duration:g} s {where}", file=sys.stderr)
    incomplete = None
    try:
        results = execute(tasks, dataclasses.replace(settings, jobs=jobs), _progress,
                          lambda line: print(f"{PROG}: {line}", file=sys.stderr, flush=True))
    except ConfigError as exc:  # an unreachable --scheduler
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except StudyIncomplete as exc:  # the cluster was lost: what came back is written, marked so
        results = exc.results
        incomplete = f"{exc}; {len(results)} of {len(tasks)} runs finished"
    checks = graph_spot_check(settings) if settings.graph_cells and incomplete is None else []
    wall = time.perf_counter() - started

    try:  # the default directory is made only now: a refused or interrupted study leaves none
        settings = new_output(args, settings)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        written = write_report(settings, results, checks, command=command, wall_s=wall, jobs=jobs,
                               provenance=provenance(), incomplete=incomplete)
    except OSError as exc:
        print(f"{PROG}: {settings.out}: cannot write the results ({describe_os_error(exc)})", file=sys.stderr)
        return EXIT_BAD_INPUT
    for path in written:
        print(path)
    # A run that failed (a law that raised, a state that diverged): one line each; the others are in the report.
    lost = [r for r in results if r.error is not None]
    for r in lost:
        print(f"{PROG}: run failed ({r.task.group}/{r.task.variant}): {r.error}", file=sys.stderr)
    if incomplete is not None:
        print(f"{PROG}: {incomplete}, written to {settings.out} marked incomplete", file=sys.stderr)
        return EXIT_RUN_FAILED
    failed = [c for c in checks if c.error or not c.identical]
    for c in failed:
        print(f"{PROG}: graph spot check {c.controller}/{c.trajectory}: "
              f"{c.error or 'graph and in-process samples differ'}", file=sys.stderr)
    return EXIT_CHECK_FAILED if failed or lost else 0


def write_report(settings: Settings, results: Sequence[TaskResult], checks: Sequence[GraphCheck], *, command: str,
                 wall_s: float, jobs: int, provenance: dict[str, str], incomplete: str | None = None) -> list[Path]:
    """results.md, results.json and the figures under ``settings.out``; returns the files.
    ``incomplete``: why some planned runs are missing (the report says so at the top)."""
    from arm_controller.study.figures import write_figures  # matplotlib

    out = settings.out
    out.mkdir(parents=True, exist_ok=True)
    # A smoke run leaves out the paper's figures (arm-plot makes them; they cost most of its time);
    # an incomplete study draws none (its panels would be partly empty; the numbers are in the files).
    figures = [] if incomplete is not None else write_figures(Runs(results), out / "figures",
                                                              paper_figures=not settings.quick)
    data = out / "results.json"
    payload: dict[str, Any] = {
        "command": command, "provenance": provenance, "settings": {
            "seeds": settings.seeds, "duration_s": settings.duration, "engine": settings.engine,
            "graph_cells": settings.graph_cells,
            "graph_duration_s": settings.graph_duration, "quick": settings.quick},
        "incomplete": incomplete,
        "runs": json.loads(dump_results(results)),
        "graph_check": [c.__dict__ for c in checks],
    }
    data.write_text(json.dumps(payload, indent=1, default=str) + "\n")
    md = out / "results.md"
    md.write_text(render(settings, results, checks, command=command, wall_s=wall_s, jobs=jobs, provenance=provenance,
                         figures=figures, incomplete=incomplete))
    return [md, data, *figures]


if __name__ == "__main__":
    sys.exit(main())
