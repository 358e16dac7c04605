"""``arm-experiment``: the paper's simulation study (Section 4), printed as Tables 2 and 3.

Runs every (controller, trajectory) pair through an engine, scores each run with the
paper's metrics and prints the tables beside the paper's values, or the JSON contract:

    {"runs": [{"controller", "trajectory", "engine", "seed", "duration_s", "steps",
               "rmse": {"position": [j1, j2], "velocity": [j1, j2]}, "wall_s"}]}

with RMSE in rad and rad/s. Bad input exits with status 2 and one line naming the
parameter and what is allowed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from arm_controller import budget, paths
from arm_controller.cli import require_stdout
from arm_controller.config import ControllerConfig
from arm_controller.controllers import registry
from arm_controller.engine import RunFailed, run_inprocess
from arm_controller.paths import config_dir
from arm_controller.progress import Progress
from arm_controller.report import RunSummary, format_tables
from arm_controller.trajectories import TRAJECTORIES
from arm_controller.wire import EXIT_BAD_INPUT, EXIT_RUN_FAILED
from arm_sim import params
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs, already validated."""

    plant: PlantConfig
    controller: ControllerConfig
    config_dir: Path
    output_dir: Path | None = None
    live: dict[str, Any] | None = None  # the live node's parameters (--live), else no live view


Engine = Callable[[RunSpec, Progress | None], RunSummary]


def _inprocess(spec: RunSpec, progress: Progress | None) -> RunSummary:
    result = run_inprocess(spec.plant, spec.controller, progress.update if progress else None)
    return RunSummary(
        controller=result.controller, trajectory=result.trajectory, engine="inprocess",
        seed=result.seed, duration_s=spec.plant.duration, steps=result.steps,
        scores=result.scores(), wall_s=result.wall_s,
    )


def _graph(spec: RunSpec, progress: Progress | None, composed: bool = False) -> RunSummary:
    from arm_controller.graph import run_graph  # imports nothing of ROS itself; the nodes do

    assert spec.output_dir is not None
    result, bag = run_graph(
        spec.plant, spec.controller, spec.output_dir, progress.update if progress else None, composed=composed,
        live=spec.live,
    )
    return RunSummary(
        controller=result.controller, trajectory=result.trajectory, engine=result.engine,
        seed=result.seed, duration_s=spec.plant.duration, steps=result.steps,
        scores=result.scores(), wall_s=result.wall_s, bag=str(bag),
    )


def _composed(spec: RunSpec, progress: Progress | None) -> RunSummary:
    return _graph(spec, progress, composed=True)


# graph: plant, controller, recorder as separate processes; composed: the same nodes in
# one process on one executor; inprocess: the ROS-free lockstep engine.
ENGINES: dict[str, Engine] = {"graph": _graph, "composed": _composed, "inprocess": _inprocess}
DEFAULT_ENGINE = "graph"
# --live: the Foxglove live view (arm_controller.nodes.live_node), its port and rate.
DEFAULT_LIVE_PORT = 8765
DEFAULT_LIVE_RATE = 100.0
MAX_LIVE_RATE = 10_000.0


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


# Keys a run's configuration gets from the command line or the engine, never from --set or
# a parameter file: (target kind, key) -> what to do instead.
CLI_OWNED = {
    ("plant", "seed"): "the command line sets the seed: use --seed",
    ("plant", "duration"): "the command line sets the duration: use --duration",
    ("plant", "initial_position"): "the engines start the arm on the reference (q(0) = qd(0)); it cannot be set",
    ("plant", "initial_velocity"): "the engines start the arm on the reference (q'(0) = qd'(0)); it cannot be set",
    ("controller", "trajectory"): "the command line sets the trajectory: use --trajectories",
    ("controller", "controller_type"): "the command line sets the controller: use --controllers",
}
# In a parameter file these are honoured: plant.yaml's seed and duration are the defaults
# of --seed and --duration (the options win); <type>.yaml's controller_type must be <type>.
FILE_HONOURED = frozenset({("plant", "seed"), ("plant", "duration"), ("controller", "controller_type")})


@dataclass(frozen=True)
class Override:
    """One ``--set TARGET.KEY=VALUE``: VALUE parsed as YAML 1.2 (``1e6`` is a number)."""

    target: str
    key: str
    value: Any
    text: str

    @property
    def source(self) -> str:
        """Where the value came from, for error messages."""
        return f"--set {self.text}"


def parse_overrides(items: Sequence[str]) -> list[Override]:
    """``--set TARGET.KEY=VALUE`` items, refusing keys the command line owns.

    TARGET is ``plant``, ``controller`` (every planned controller that has KEY) or a
    controller type."""
    out: list[Override] = []
    targets = ("plant", "controller", *registry.controller_types())
    for item in items:
        name, sep, text = item.partition("=")
        target, dot, key = name.partition(".")
        if not sep or not dot or target not in targets or not key:
            raise ConfigError("--set", f"got {item!r}; expected TARGET.KEY=VALUE with TARGET in {', '.join(targets)}")
        try:
            value = params.load_yaml(text)
        except yaml.YAMLError:
            raise ConfigError("--set", f"got {item!r}; VALUE is not valid YAML") from None
        owner = CLI_OWNED.get(("plant" if target == "plant" else "controller", key))
        if owner is not None:
            raise ConfigError(key, owner, f"--set {item}")
        out.append(Override(target, key, value, item))
    return out


def _settable(kind: str, names: Iterable[str]) -> list[str]:
    return [n for n in names if (kind, n) not in CLI_OWNED]


def resolve_overrides(overrides: Sequence[Override], controllers: Sequence[str]
                      ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """(plant values, values per planned controller), each checked against its config.

    A key no planned run uses is refused: a controller type not planned, or a key that
    is not a parameter of the target (the closest valid one is named)."""
    plant_params = {p.name: p for p in params.schema(PlantConfig)}
    plant: dict[str, Any] = {}
    per: dict[str, dict[str, Any]] = {c: {} for c in controllers}
    for o in overrides:
        if o.target == "plant":
            if o.key not in plant_params:
                raise ConfigError(o.key, params.unknown_message(o.key, _settable("plant", plant_params)), o.source)
            plant[o.key] = plant_params[o.key].check(o.value, o.source)
            continue
        if o.target != "controller" and o.target not in controllers:
            raise ConfigError(o.key, f"{o.target} is not among the planned controllers ({', '.join(controllers)}): "
                              f"no run uses it; add it to --controllers or drop this --set", o.source)
        aimed = controllers if o.target == "controller" else [o.target]
        schemas = {c: {p.name: p for p in params.schema(registry.config_class(c))} for c in aimed}
        users = [c for c in aimed if o.key in schemas[c]]
        if not users:
            known = sorted({name for s in schemas.values() for name in _settable("controller", s)})
            what = f"not a parameter of {' or '.join(aimed)}"
            raise ConfigError(o.key, params.unknown_message(o.key, known, what), o.source)
        for c in users:
            per[c][o.key] = schemas[c][o.key].check(o.value, o.source)
    return plant, per


def load_plant(directory: Path, overrides: Mapping[str, Any]) -> PlantConfig:
    """The plant's config from ``directory``'s model.yaml (the shared model) and plant.yaml."""
    values = params.read_node_file(directory / "plant.yaml", "plant", PlantConfig, ArmParameters)
    values.update(overrides)
    return params.parse(PlantConfig, values, str(directory / "plant.yaml"))


def load_controller(directory: Path, controller_type: str, overrides: Mapping[str, Any]) -> ControllerConfig:
    """The config of ``controller_type`` from ``directory/<type>.yaml`` (else its plugin's file)."""
    path = registry.parameter_file(directory, controller_type)
    cls = registry.config_class(controller_type)
    values = params.read_node_file(path, "controller", cls, ArmParameters, directory)  # + model.yaml's model
    values.update(overrides)
    return params.parse(cls, values, str(path))


def check_files(directory: Path, controllers: Sequence[str]) -> None:
    """Refuse a parameter file that sets what the command line or the engine owns.

    A file is honoured completely or refused: plant.yaml's ``seed`` and ``duration`` are
    honoured (as defaults of --seed and --duration); a ``trajectory`` or
    ``initial_position`` in a file would be silently replaced, so it is refused."""
    files = [("plant", directory / "plant.yaml", "plant")]
    files += [("controller", registry.parameter_file(directory, c), "controller") for c in controllers]
    for kind, path, node in files:
        for key in params.read_parameter_file(path, node):
            owner = CLI_OWNED.get((kind, key))
            if owner is not None and (kind, key) not in FILE_HONOURED:
                raise ConfigError(key, f"{owner}; remove it from the file", str(path))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-experiment``."""
    parser = argparse.ArgumentParser(prog="arm-experiment", description=__doc__.split("\n")[0])
    parser.add_argument("--engine", default=DEFAULT_ENGINE,
                        help=f"one of {', '.join(ENGINES)} (default {DEFAULT_ENGINE})")
    parser.add_argument("--controllers", default=None,
                        help="comma list of installed control laws (default: all of them)")
    parser.add_argument("--trajectories", default="periodic,aperiodic", help="comma list (default: both)")
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds of simulated time (default: plant.yaml's duration, 10); "
                             "given, it wins over the file")
    parser.add_argument("--seed", type=int, default=None,
                        help="disturbance seed (default: plant.yaml's seed, 0); given, it wins over the file")
    parser.add_argument("--format", default="table", help="table or json (default table)")
    parser.add_argument("--config-dir", type=Path, default=None,
                        help="parameter files (default: the package's config/)")
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="where graph and composed runs put their bags, created if missing "
                             "(default: a new runs/<date-time>[-N])")
    parser.add_argument("--set", action="append", default=[], metavar="TARGET.KEY=VALUE",
                        help="override a parameter: TARGET is plant, controller (every planned controller with KEY) "
                             "or a planned controller type; seed, duration, trajectory have their own options")
    parser.add_argument("--no-progress", action="store_true", help="no progress display")
    parser.add_argument("--live", action="store_true",
                        help="graph and composed engines: serve each run to Foxglove over WebSocket "
                             "(one more node, `live`; see README, Foxglove)")
    parser.add_argument("--live-port", type=int, default=DEFAULT_LIVE_PORT,
                        help=f"with --live: the WebSocket port (default {DEFAULT_LIVE_PORT}; 0: any free port)")
    parser.add_argument("--live-rate", type=float, default=DEFAULT_LIVE_RATE,
                        help=f"with --live: messages per second per lockstep topic (default {DEFAULT_LIVE_RATE:g})")
    return parser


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
    return {"port": args.live_port, "rate": float(args.live_rate)}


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
    if args.engine not in ENGINES:
        raise ConfigError("--engine", f"got {args.engine!r}; expected one of {', '.join(ENGINES)}")
    if args.format not in ("table", "json"):
        raise ConfigError("--format", f"got {args.format!r}; expected table or json")
    installed = registry.controller_types()
    controllers = _names(args.controllers if args.controllers is not None else ",".join(installed), installed,
                         "--controllers")
    trajectories = _names(args.trajectories, tuple(TRAJECTORIES), "--trajectories")
    live = live_parameters(args)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigError("--duration", f"got {args.duration!r}; expected a number of seconds > 0")
    if args.seed is not None and not 0 <= args.seed <= params.INT64_MAX:
        raise ConfigError("--seed", f"got {args.seed!r}; expected an integer in [0, {params.INT64_MAX}] (int64)")
    directory = args.config_dir or config_dir()
    plant_set, controller_set = resolve_overrides(parse_overrides(args.set), controllers)
    check_files(directory, controllers)
    given = {k: v for k, v in (("duration", args.duration), ("seed", args.seed)) if v is not None}
    plant = load_plant(directory, {**plant_set, **given})
    key, source = ("--duration", "") if args.duration is not None else ("duration", str(directory / "plant.yaml"))
    budget.check_samples(plant.steps, plant.dt, plant.duration, key, source)
    budget.check_memory(args.engine, plant.steps, key, budget.memory_available())
    runs = [f"{c}-{t}" for t in trajectories for c in controllers]
    target = check_output(args.engine, args.output_dir, runs)
    if target is not None:
        budget.check_disk([plant.steps] * len(runs), target, key, budget.disk_free(target))
    controls = {(c, t): load_controller(directory, c, {**controller_set[c], "trajectory": t})
                for t in trajectories for c in controllers}
    output = None if target is None else make_output(args.output_dir)  # last: a refused plan creates nothing
    return [RunSpec(plant, controls[c, t], directory, output, live) for t in trajectories for c in controllers]


def main(argv: Sequence[str] | None = None) -> int:
    """Plan, run and print the experiment; see the README for the exit statuses.

    SIGINT, SIGTERM and SIGHUP stop the current run (a graph within 2 s, its bag closed
    and marked interrupted) and end the tool with one line and 130, 143 or 129; no free
    ROS domain ends it with one line and 2.
    """
    import io

    from arm_controller.cli import Interrupted, guard
    from arm_controller.isolation import NoFreeDomainError

    def experiment() -> int:
        args = build_parser().parse_args(argv)
        try:
            specs = plan(args)
        except ConfigError as exc:
            print(f"arm-experiment: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        engine = ENGINES[args.engine]
        if args.engine in ("graph", "composed"):
            print(f"arm-experiment: bags go to {specs[0].output_dir}", file=sys.stderr)
        if specs[0].live is not None:
            port = specs[0].live["port"]
            where = f"ws://127.0.0.1:{port}" if port else "a free port (named in logs/<run>-live.log)"
            print(f"arm-experiment: live view on {where} for each run "
                  "(Foxglove: Open connection; layout docs/foxglove/arm_controller.json)", file=sys.stderr)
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
        if args.format == "json":
            print(json.dumps({"runs": [s.as_json() for s in summaries]}, indent=2))
        elif summaries:
            print(format_tables(summaries))
        return EXIT_RUN_FAILED if failed else 0

    return guard("arm-experiment", experiment)


if __name__ == "__main__":
    sys.exit(main())
