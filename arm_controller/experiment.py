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
import sys
from datetime import datetime
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from arm_sim import params
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig

from arm_controller.config import CONFIG_CLASSES, CONTROLLER_TYPES, ControllerConfig
from arm_controller.engine import RunFailed, run_inprocess
from arm_controller.paths import config_dir
from arm_controller.progress import Progress
from arm_controller.report import RunSummary, format_tables
from arm_controller.trajectories import TRAJECTORIES

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 1


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs, already validated."""

    plant: PlantConfig
    controller: ControllerConfig
    config_dir: Path
    output_dir: Path | None = None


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
        spec.plant, spec.controller, spec.output_dir, progress.update if progress else None, composed=composed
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


def _names(text: str, allowed: Sequence[str], option: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    for name in names:
        if name not in allowed:
            raise ConfigError(option, f"got {name!r}; expected a comma list of {', '.join(allowed)}")
    if not names:
        raise ConfigError(option, f"got an empty list; expected a comma list of {', '.join(allowed)}")
    return names


def parse_overrides(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``--set TARGET.KEY=VALUE`` (VALUE in YAML) -> {TARGET: {KEY: VALUE}}.

    TARGET is ``plant``, ``controller`` (every controller) or a controller type."""
    out: dict[str, dict[str, Any]] = {}
    targets = ("plant", "controller", *CONTROLLER_TYPES)
    for item in items:
        name, sep, text = item.partition("=")
        target, dot, key = name.partition(".")
        if not sep or not dot or target not in targets or not key:
            raise ConfigError("--set", f"got {item!r}; expected TARGET.KEY=VALUE with TARGET in {', '.join(targets)}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError("--set", f"got {item!r}; VALUE is not valid YAML") from None
        out.setdefault(target, {})[key] = value
    return out


def load_plant(directory: Path, overrides: Mapping[str, Any]) -> PlantConfig:
    values = params.read_parameter_file(directory / "plant.yaml", "plant")
    values.update(overrides)
    return params.parse(PlantConfig, values, str(directory / "plant.yaml"))


def load_controller(directory: Path, controller_type: str, overrides: Mapping[str, Any]) -> ControllerConfig:
    path = directory / f"{controller_type}.yaml"
    values = params.read_parameter_file(path, "controller")
    values.update(overrides)
    return params.parse(CONFIG_CLASSES[controller_type], values, str(path))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="arm-experiment", description=__doc__.split("\n")[0])
    parser.add_argument("--engine", default=DEFAULT_ENGINE, help=f"one of {', '.join(ENGINES)} (default {DEFAULT_ENGINE})")
    parser.add_argument("--controllers", default=",".join(CONTROLLER_TYPES), help="comma list (default: all)")
    parser.add_argument("--trajectories", default="periodic,aperiodic", help="comma list (default: both)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of simulated time (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="disturbance seed (default 0)")
    parser.add_argument("--format", default="table", help="table or json (default table)")
    parser.add_argument("--config-dir", type=Path, default=None, help="parameter files (default: the package's config/)")
    parser.add_argument("--output-dir", type=Path, default=None, help="where graph runs put their bags (default runs/<date-time>)")
    parser.add_argument("--set", action="append", default=[], metavar="TARGET.KEY=VALUE",
                        help="override a parameter: TARGET is plant, controller or a controller type")
    parser.add_argument("--no-progress", action="store_true", help="no progress display")
    return parser


def plan(args: argparse.Namespace) -> list[RunSpec]:
    """Validate every input and build the run list, before anything runs."""
    if args.engine not in ENGINES:
        raise ConfigError("--engine", f"got {args.engine!r}; expected one of {', '.join(ENGINES)}")
    if args.format not in ("table", "json"):
        raise ConfigError("--format", f"got {args.format!r}; expected table or json")
    controllers = _names(args.controllers, CONTROLLER_TYPES, "--controllers")
    trajectories = _names(args.trajectories, tuple(TRAJECTORIES), "--trajectories")
    if not args.duration > 0:
        raise ConfigError("--duration", f"got {args.duration!r}; expected a number of seconds > 0")
    if args.seed < 0:
        raise ConfigError("--seed", f"got {args.seed!r}; expected an integer >= 0")
    directory = args.config_dir or config_dir()
    output = args.output_dir or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    overrides = parse_overrides(args.set)
    plant = load_plant(directory, {**overrides.get("plant", {}), "duration": args.duration, "seed": args.seed})
    specs = []
    for trajectory in trajectories:
        for ctype in controllers:
            values = {**overrides.get("controller", {}), **overrides.get(ctype, {}), "trajectory": trajectory}
            specs.append(RunSpec(plant, load_controller(directory, ctype, values), directory, output))
    return specs


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        specs = plan(args)
    except ConfigError as exc:
        print(f"arm-experiment: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    engine = ENGINES[args.engine]
    if args.engine in ("graph", "composed"):
        print(f"arm-experiment: bags go to {specs[0].output_dir}", file=sys.stderr)
    summaries: list[RunSummary] = []
    failed = 0
    for spec in specs:
        label = f"{spec.controller.controller_type}/{spec.controller.trajectory}"
        progress = None if args.no_progress else Progress(label, spec.plant.duration)
        try:
            summaries.append(engine(spec, progress))
        except RunFailed as exc:
            failed += 1
            print(f"arm-experiment: run failed: {exc}", file=sys.stderr)
        finally:
            if progress is not None:
                progress.close()
    if args.format == "json":
        print(json.dumps({"runs": [s.as_json() for s in summaries]}, indent=2))
    elif summaries:
        print(format_tables(summaries))
    return EXIT_RUN_FAILED if failed else 0


if __name__ == "__main__":
    sys.exit(main())
