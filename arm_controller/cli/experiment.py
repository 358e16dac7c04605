"""``arm-experiment``: the paper's simulation study (Section 4), printed as Tables 2 and 3.

Runs every (controller, trajectory) pair, for one seed or several (``--seeds``), through
an engine (graph, composed, inprocess, or batch: all runs at once in one compiled loop,
:mod:`arm_controller.engines.batch`), scores each run with the paper's metrics and prints
the tables beside the paper's values, or the JSON contract:

    {"runs": [{"controller", "trajectory", "engine", "seed", "duration_s", "steps",
               "rmse": {"position": [j1, j2], "velocity": [j1, j2]}, "wall_s"}]}

with RMSE in rad and rad/s. Bad input exits with status 2 and one line naming the
parameter and what is allowed.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from arm_controller import paths
from arm_controller.analysis.report import RunSummary, format_seed_tables, format_tables
from arm_controller.cli.common import LawListingParser, add_arm_option, check_arm, require_stdout, skipped_note
from arm_controller.controllers import registry
from arm_controller.engines import budget
from arm_controller.engines.experiment import (
    BATCH,
    DEFAULT_ENGINE,
    ENGINE_NAMES,
    ENGINES,
    RunSpec,
    check_files,
    load_controller,
    load_plant,
    parse_overrides,
    parse_seeds,
    resolve_overrides,
    run_batch,
)
from arm_controller.engines.inprocess import RunFailed
from arm_controller.engines.live import LiveView, LiveViewError, check_port
from arm_controller.engines.switching import parse_switch, read_switch_run
from arm_controller.paths import config_dir
from arm_controller.progress import BatchProgress, Progress
from arm_controller.trajectories import TRAJECTORIES
from arm_controller.wire import EXIT_BAD_INPUT, EXIT_RUN_FAILED, check_namespace
from arm_sim import params
from arm_sim.params import ConfigError

# --live: the Foxglove live view (arm_controller.nodes.live_node), its port and rate.
DEFAULT_LIVE_PORT = 8765
DEFAULT_LIVE_RATE = 100.0
MAX_LIVE_RATE = 10_000.0
LIVE_HOST = "127.0.0.1"


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-experiment``."""
    parser = LawListingParser(prog="arm-experiment", description=__doc__.split("\n")[0])
    add_arm_option(parser)
    parser.add_argument("--engine", default=DEFAULT_ENGINE,
                        help=f"one of {', '.join(ENGINE_NAMES)} (default {DEFAULT_ENGINE})")
    parser.add_argument("--controllers", default=None,
                        help="comma list of installed control laws (default: all of them that load)")
    parser.add_argument("--trajectories", default="periodic,aperiodic", help="comma list (default: both)")
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds of simulated time (default: plant.yaml's duration, 10); "
                             "given, it wins over the file")
    parser.add_argument("--seed", type=int, default=None,
                        help="disturbance seed (default: plant.yaml's seed, 0); given, it wins over the file")
    parser.add_argument("--seeds", default=None,
                        help="several seeds, a range 0-19 or a comma list 0,3,7 (instead of --seed); "
                             "graph and composed bags go to <output-dir>/seed-<N>/")
    parser.add_argument("--format", default="table", help="table or json (default table)")
    parser.add_argument("--per-seed", action="store_true",
                        help="with --seeds: one pair of tables per seed (default: one pair over all seeds, each "
                             "cell the mean +- the half-width of its t-interval at 0.95)")
    parser.add_argument("--config-dir", type=Path, default=None,
                        help="parameter files (default: the package's config/)")
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="where graph and composed runs put their bags, created if missing "
                             "(default: a new runs/<date-time>[-N])")
    parser.add_argument("--set", action="append", default=[], metavar="TARGET.KEY=VALUE",
                        help="override a parameter: TARGET is plant, controller (every planned controller with KEY) "
                             "or a planned controller type; seed, duration, trajectory have their own options")
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="graph and composed engines: run every node under the ROS namespace NS (e.g. /arm); "
                             "the bags record the namespaced topics, /clock and /diagnostics stay absolute")
    parser.add_argument("--switch", default=None, metavar="LAW:TIME,...",
                        help="graph engine: one run per trajectory in which the law in command switches while the "
                             "arm moves, e.g. pid:0,nftsmc_arbnn:3.0 (each law from its sim time on; bumpless "
                             "take-over, docs/hardware.md); prints the torque jump at each switch")
    parser.add_argument("--no-progress", action="store_true", help="no progress display")
    parser.add_argument("--live", action="store_true",
                        help="graph and composed engines: serve the runs to Foxglove over WebSocket, one server "
                             "for all of them (a `live` node per run; see docs/foxglove.md)")
    parser.add_argument("--live-port", type=int, default=DEFAULT_LIVE_PORT,
                        help=f"with --live: the WebSocket port (default {DEFAULT_LIVE_PORT}; 0: any free port)")
    parser.add_argument("--live-rate", type=float, default=DEFAULT_LIVE_RATE,
                        help=f"with --live: messages per second per lockstep topic (default {DEFAULT_LIVE_RATE:g})")
    return parser


def _names(text: str, allowed: Sequence[str], option: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    for name in names:
        if name not in allowed:
            raise ConfigError(option, f"got {name!r}; expected a comma list of {', '.join(allowed)}")
        if names.count(name) > 1:
            raise ConfigError(option, f"got {name!r} twice; each run is named <controller>-<trajectory>, once")
    if not names:
        raise ConfigError(option, f"got an empty list; expected a comma list of {', '.join(allowed)}")
    return names


def controller_names(text: str | None, option: str = "--controllers") -> list[str]:
    """The laws of a ``--controllers`` comma list, each resolved (a broken or ambiguous one is a
    one-line PluginError naming its distribution); None: every installed law that loads."""
    if text is None:
        return list(registry.controller_types())
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError(option, f"got an empty list; expected a comma list of {', '.join(registry.listing())}")
    for name in names:
        registry.get(name, option)
        if names.count(name) > 1:
            raise ConfigError(option, f"got {name!r} twice; each run is named <controller>-<trajectory>, once")
    return names


def live_parameters(args: argparse.Namespace) -> dict[str, Any] | None:
    """The live node's parameters from --live, --live-port, --live-rate (None without --live)."""
    if not args.live:
        if args.live_port != DEFAULT_LIVE_PORT or args.live_rate != DEFAULT_LIVE_RATE:
            raise ConfigError("--live-port/--live-rate", "given without --live; add --live")
        return None
    if args.engine not in budget.RECORDING_ENGINES:
        raise ConfigError("--live", f"the {args.engine} engine runs no ROS graph; use --engine graph or composed")
    if not 0 <= args.live_port <= 65535:
        raise ConfigError("--live-port", f"got {args.live_port}; expected an integer in [0, 65535]")
    if not 0 < args.live_rate <= MAX_LIVE_RATE:
        raise ConfigError("--live-rate", f"got {args.live_rate!r}; expected a float in (0, {MAX_LIVE_RATE:g}]")
    check_port(LIVE_HOST, args.live_port)  # before anything is created; the live session binds it for real
    return {"host": LIVE_HOST, "port": args.live_port, "rate": float(args.live_rate)}


def _output_error(path: Path, exc: OSError, given: bool) -> ConfigError:
    key = "--output-dir" if given else "output directory (default runs/, or give --output-dir)"
    return ConfigError(key, f"{path}: cannot write run files there ({exc.strerror or exc})")


def check_output(engine: str, output_dir: Path | None, runs: Sequence[str]) -> Path | None:
    """Where the invocation's files will go, checked but not yet created (None: inprocess).

    An explicit --output-dir must be (or be creatable as) a writable directory that holds
    none of the planned runs (``<controller>-<trajectory>``); the default is a new
    directory under ``runs/``."""
    if engine not in budget.RECORDING_ENGINES:
        if output_dir is not None:
            raise ConfigError("--output-dir", f"the {engine} engine writes no files; use --engine graph or composed")
        return None
    target = output_dir if output_dir is not None else Path("runs")
    try:
        paths.check_writable(target)
    except OSError as exc:
        raise _output_error(target, exc, output_dir is not None) from None
    if output_dir is not None:
        taken = [name for name in runs
                 if (output_dir / name).exists() or (output_dir / "params" / f"{name}-plant.yaml").exists()]
        if taken:
            raise ConfigError("--output-dir", f"{output_dir} already holds run {taken[0]}: choose a new directory")
    return target


def make_output(output_dir: Path | None) -> Path:
    """Create the invocation's directory: the explicit one (parents too), else a new
    ``runs/<date-time>`` made exclusively (``-2``, ``-3``... when another invocation
    took the name), never an existing one."""
    target = output_dir if output_dir is not None else Path("runs")
    try:
        if output_dir is None:
            return paths.new_run_dir(target, datetime.now().strftime("%Y%m%d-%H%M%S"))
        return paths.writable_dir(output_dir)
    except OSError as exc:
        raise _output_error(target, exc, output_dir is not None) from None


def plan(args: argparse.Namespace) -> list[RunSpec]:
    """Validate every input and build the run list, before anything runs.

    Bad input, a run too short to score or too long for the memory or disk at hand, and
    an output directory that cannot be written all raise ConfigError here; a closed
    stdout raises OSError."""
    require_stdout()  # OSError: one line and exit 2 through cli.guard
    if args.engine not in ENGINE_NAMES:
        raise ConfigError("--engine", f"got {args.engine!r}; expected one of {', '.join(ENGINE_NAMES)}")
    if args.format not in ("table", "json"):
        raise ConfigError("--format", f"got {args.format!r}; expected table or json")
    if args.switch is not None:
        if args.controllers is not None:
            raise ConfigError("--controllers", "given with --switch, which names the laws")
        if args.engine != "graph" or args.live or args.namespace:
            raise ConfigError("--switch", "runs on the graph engine only, without --live or --namespace")
        args.controllers = ",".join(dict.fromkeys(s.law for s in parse_switch(args.switch,
                                                                               registry.controller_types())))
    controllers = controller_names(args.controllers)
    trajectories = _names(args.trajectories, tuple(TRAJECTORIES), "--trajectories")
    live = live_parameters(args)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigError("--duration", f"got {args.duration!r}; expected a number of seconds > 0")
    if args.seed is not None and not 0 <= args.seed <= params.INT64_MAX:
        raise ConfigError("--seed", f"got {args.seed!r}; expected an integer in [0, {params.INT64_MAX}] (int64)")
    namespace = check_namespace(args.namespace)
    if namespace and args.engine not in budget.RECORDING_ENGINES:
        raise ConfigError("--namespace", f"the {args.engine} engine runs no ROS graph; use --engine graph or composed")
    seeds = None if args.seeds is None else parse_seeds(args.seeds)
    if seeds is not None and args.seed is not None:
        raise ConfigError("--seeds", "given with --seed; use one of them")
    if args.per_seed and seeds is None:
        raise ConfigError("--per-seed", "given without --seeds; one seed always prints one pair of tables")
    directory = args.config_dir or config_dir()
    plant_set, controller_set = resolve_overrides(parse_overrides(args.set), controllers)
    check_files(directory, controllers)
    given = {k: v for k, v in (("duration", args.duration), ("seed", args.seed)) if v is not None}
    plant = load_plant(directory, {**plant_set, **given})
    key, source = ("--duration", "") if args.duration is not None else ("duration", str(directory / "plant.yaml"))
    budget.check_samples(plant.steps, plant.dt, plant.duration, key, source)
    seeds = seeds or [plant.seed]
    per_seed = len(trajectories) * len(controllers)
    budget.check_memory(args.engine, plant.steps, key, budget.memory_available(),
                        workers=min(per_seed * len(seeds), budget.BATCH_CHUNK) if args.engine == BATCH else 1)
    # One seed: <output>/<controller>-<trajectory>; several: <output>/seed-<N>/<controller>-<trajectory>.
    prefix = [""] if len(seeds) == 1 else [f"seed-{s}/" for s in seeds]
    runs = [f"{p}{c}-{t}" for p in prefix for t in trajectories for c in controllers]
    target = check_output(args.engine, args.output_dir, runs)
    if target is not None:
        budget.check_disk([plant.steps] * len(runs), target, key, budget.disk_free(target))
    controls = {(c, t): load_controller(directory, c, {**controller_set[c], "trajectory": t})
                for t in trajectories for c in controllers}
    arm = check_arm(args.arm, plant, {c: controls[c, trajectories[0]] for c in controllers}, directory)
    output = None if target is None else make_output(args.output_dir)  # last: a refused plan creates nothing
    specs = []
    for seed in seeds:
        seeded = dataclasses.replace(plant, seed=seed)
        where = output if output is None or len(seeds) == 1 else output / f"seed-{seed}"
        specs += [RunSpec(seeded, controls[c, t], directory, where, namespace, live, arm) for t in trajectories
                  for c in controllers]
    return specs


def _print(summaries: Sequence[RunSummary], form: str, per_seed: bool = False) -> None:
    """The JSON contract (every run), or Tables 2 and 3: one pair over the seeds (mean and
    interval per cell), or one pair per seed with ``per_seed`` or a single seed."""
    if form == "json":
        print(json.dumps({"runs": [s.as_json() for s in summaries]}, indent=2))
        return
    seeds = list(dict.fromkeys(s.seed for s in summaries))
    if len(seeds) > 1 and not per_seed:
        text = [format_seed_tables(summaries)]
    else:
        text = [format_tables([s for s in summaries if s.seed == seed]) for seed in seeds]
    if text:
        print("\n".join(text))


def _switching(args: argparse.Namespace, specs: Sequence[RunSpec]) -> int:
    """``--switch``: one graph run per (seed, trajectory) with the laws switching; the jumps and RMSE."""
    from arm_controller.engines.graph import run_switching

    switches = parse_switch(args.switch, registry.controller_types())
    groups: dict[tuple[int, str], list[RunSpec]] = {}
    for spec in specs:
        groups.setdefault((spec.plant.seed, spec.controller.trajectory), []).append(spec)
    out: list[dict[str, Any]] = []
    failed = 0
    for (seed, trajectory), group in groups.items():
        where = group[0].output_dir
        assert where is not None
        try:
            bag = run_switching(group[0].plant, [g.controller for g in group], switches, where, arm=group[0].arm)
        except RunFailed as exc:
            failed += 1
            print(f"arm-experiment: run failed: {exc}", file=sys.stderr)
            continue
        run = read_switch_run(bag)
        out.append({
            "trajectory": trajectory, "seed": seed, "engine": "graph", "steps": len(run.laws), "bag": str(bag),
            "schedule": [{"controller": s.law, "from_s": s.time_s} for s in switches],
            "rmse": {"position": list(run.position_rmse)},
            "switches": [{"step": r.step, "time_s": r.time_s, "from": r.before, "to": r.after,
                          "torque_jump": list(r.jump), "largest_step_before": r.typical} for r in run.reports()],
        })
    if args.format == "json":
        print(json.dumps({"switch_runs": out}, indent=2))
    for run_json in out if args.format == "table" else ():
        rmse = ", ".join(f"{x:.4g}" for x in run_json["rmse"]["position"])
        print(f"{args.switch} on {run_json['trajectory']} (seed {run_json['seed']}, {run_json['steps']} steps): "
              f"position RMSE [{rmse}] rad; bag {run_json['bag']}")
        for r in run_json["switches"]:
            jump = ", ".join(f"{x:.4g}" for x in r["torque_jump"])
            print(f"  step {r['step']} (t = {r['time_s']:.4f} s) {r['from']} -> {r['to']}: torque jump [{jump}] N m "
                  f"(largest one-step change in the 100 steps before: {r['largest_step_before']:.4g} N m)")
    return EXIT_RUN_FAILED if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Plan, run and print the experiment; see docs/integrity.md for the exit statuses.

    SIGINT, SIGTERM and SIGHUP stop the current run (a graph within 2 s, its bag closed
    and marked interrupted) and end the tool with one line and 130, 143 or 129; no free
    ROS domain ends it with one line and 2.
    """
    import io

    from arm_controller.cli.common import guard
    from arm_controller.engines.isolation import NoFreeDomainError
    from arm_controller.signals import Interrupted

    def run_all(specs: list[RunSpec], args: argparse.Namespace) -> int:
        engine = ENGINES[args.engine]
        summaries: list[RunSummary] = []
        finished: list[str] = []
        failed = 0
        for spec in specs:
            label = f"{spec.controller.controller_type}/{spec.controller.trajectory}"
            # Without a display the progress is still followed, for the line on a signal.
            progress = Progress(label, spec.plant.duration, stream=io.StringIO() if args.no_progress else None)
            show = not args.no_progress
            try:
                summaries.append(engine(spec, progress))
                finished.append(label)
            except RunFailed as exc:
                failed += 1
                finished.append(f"{label} (failed)")
                print(f"arm-experiment: run failed: {exc}", file=sys.stderr)
            except NoFreeDomainError as exc:
                show = False
                print(f"arm-experiment: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
            except Interrupted as exc:
                show = False
                if progress.stream.isatty():
                    progress.stream.write("\r\033[K")
                where = (str(exc) if str(exc) != f"interrupted by {exc.name}" else
                         f"{label} interrupted by {exc.name} at sim t = {progress.fraction * spec.plant.duration:.3f}"
                         f" of {spec.plant.duration:g} s")
                done = f"finished {len(finished)} of {len(specs)} run(s)" + (
                    f" ({', '.join(finished)})" if finished else "")
                print(f"arm-experiment: {where}; {done}", file=sys.stderr)
                return exc.exit_code
            finally:
                if show:
                    progress.close()
        _print(summaries, args.format, args.per_seed)
        return EXIT_RUN_FAILED if failed else 0

    def experiment() -> int:
        args = build_parser().parse_args(argv)
        try:
            skipped_note("arm-experiment", args.controllers)
            specs = plan(args)
        except ConfigError as exc:
            print(f"arm-experiment: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if args.switch is not None:
            return _switching(args, specs)
        if args.engine == BATCH:
            # One display for all runs (they run at once); a signal ends it with one line, via guard.
            shown = None if args.no_progress else BatchProgress(len(specs), sum(s.plant.steps for s in specs))

            def say(line: str) -> None:
                if shown is not None:
                    shown.clear()
                print(f"arm-experiment: {line}", file=sys.stderr)

            try:
                batch_runs, failures = run_batch(specs, say, shown.update if shown is not None else None)
            except BaseException:
                if shown is not None:
                    shown.clear()
                raise
            if shown is not None:
                shown.close()
            for message in failures:
                print(f"arm-experiment: run failed: {message}", file=sys.stderr)
            _print(batch_runs, args.format, args.per_seed)
            return EXIT_RUN_FAILED if failures else 0
        if args.engine in ("graph", "composed"):
            bags = specs[0].output_dir
            assert bags is not None
            print(f"arm-experiment: bags go to {bags if specs[-1].output_dir == bags else bags.parent}",
                  file=sys.stderr)
        with contextlib.ExitStack() as stack:
            live = specs[0].live
            if isinstance(live, dict):  # one live session for every run: a client connects once
                first = specs[0].output_dir
                assert first is not None
                top = first if specs[-1].output_dir == first else first.parent
                view = stack.enter_context(LiveView(live, top / "logs" / "live.log"))
                try:
                    port = view.start()
                except ConfigError as exc:
                    print(f"arm-experiment: {exc}", file=sys.stderr)
                    return EXIT_BAD_INPUT
                except LiveViewError as exc:
                    print(f"arm-experiment: {exc}", file=sys.stderr)
                    return EXIT_RUN_FAILED
                specs = [dataclasses.replace(spec, live=view) for spec in specs]
                print(f"arm-experiment: live view on ws://{LIVE_HOST}:{port} for all {len(specs)} run(s) "
                      "(Foxglove: Open connection; layout docs/foxglove/arm_controller.json)", file=sys.stderr)
            return run_all(specs, args)

    return guard("arm-experiment", experiment)


if __name__ == "__main__":
    sys.exit(main())
