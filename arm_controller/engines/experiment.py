"""The experiment plan: validated runs from the command line and the parameter files, and the engines that run them.

Used by ``arm-experiment`` (:mod:`arm_controller.cli.experiment`) and the study.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.report import RunSummary
from arm_controller.controllers import registry
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines import budget
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.engines.live import LiveView
from arm_controller.progress import Progress
from arm_controller.signals import Interrupted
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
    namespace: str = ""  # graph engines: every node under this ROS namespace ("" none)
    # The live view (--live): the live node's parameters (a view for the run alone), or the
    # invocation's started LiveView (arm_controller.engines.live), else none.
    live: dict[str, Any] | LiveView | None = None
    arm: str = ""  # graph engines: the plant's urdf parameter (a URDF path, checked; "": the paper's arm)


Engine = Callable[[RunSpec, Progress | None], RunSummary]


def _inprocess(spec: RunSpec, progress: Progress | None) -> RunSummary:
    result = run_inprocess(spec.plant, spec.controller, progress.update if progress else None)
    return RunSummary(
        controller=result.controller, trajectory=result.trajectory, engine="inprocess",
        seed=result.seed, duration_s=spec.plant.duration, steps=result.steps,
        scores=score_run(result), wall_s=result.wall_s,
    )


def _graph(spec: RunSpec, progress: Progress | None, composed: bool = False) -> RunSummary:
    from arm_controller.engines.graph import run_graph  # imports nothing of ROS itself; the nodes do

    assert spec.output_dir is not None
    result, bag = run_graph(
        spec.plant, spec.controller, spec.output_dir, progress.update if progress else None, composed=composed,
        namespace=spec.namespace, live=spec.live, arm=spec.arm,
    )
    return RunSummary(
        controller=result.controller, trajectory=result.trajectory, engine=result.engine,
        seed=result.seed, duration_s=spec.plant.duration, steps=result.steps,
        scores=score_run(result), wall_s=result.wall_s, bag=str(bag),
    )


def _composed(spec: RunSpec, progress: Progress | None) -> RunSummary:
    return _graph(spec, progress, composed=True)


# graph: plant, controller, recorder as separate processes; composed: the same nodes in
# one process on one executor; inprocess: the ROS-free lockstep engine.
ENGINES: dict[str, Engine] = {"graph": _graph, "composed": _composed, "inprocess": _inprocess}
DEFAULT_ENGINE = "graph"
# batch: every run at once in one compiled, parallel loop (arm_controller.engines.batch);
# a law without a compiled kernel runs in process.
BATCH = "batch"
ENGINE_NAMES = (*ENGINES, BATCH)
MAX_SEEDS = 100_000


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: a range ``A-B`` (both included) or a comma list ``0,3,7`` of distinct seeds."""
    allowed = f"a range A-B or a comma list of distinct integers in [0, {params.INT64_MAX}]"
    if not text.strip():
        raise ConfigError("--seeds", f"got an empty list; expected {allowed}")
    words = [w.strip() for w in text.split(",")]
    if "" in words:  # 0,,1 or a trailing comma: a seed left out by mistake, not silently skipped
        raise ConfigError("--seeds", f"got {text!r}: an empty item (two commas in a row, or one at an end); "
                                     f"expected {allowed}")
    seeds: list[int] = []
    for word in words:
        first, dash, last = word.partition("-")
        try:
            low = int(first)
            high = int(last) if dash else low
        except ValueError:
            raise ConfigError("--seeds", f"got {text!r}; expected {allowed}") from None
        if not 0 <= low <= high <= params.INT64_MAX:
            raise ConfigError("--seeds", f"got {word!r}; expected {allowed} (A <= B)")
        if high - low + len(seeds) >= MAX_SEEDS:
            raise ConfigError("--seeds", f"got {text!r}; expected at most {MAX_SEEDS:,} seeds")
        seeds.extend(range(low, high + 1))
    if not seeds:
        raise ConfigError("--seeds", f"got an empty list; expected {allowed}")
    repeated = sorted({x for x in seeds if seeds.count(x) > 1}) if len(set(seeds)) != len(seeds) else []
    if repeated:
        raise ConfigError("--seeds", f"got seed {repeated[0]} twice; expected {allowed}")
    return seeds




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


def _cell(spec: RunSpec) -> tuple[str, str]:
    return spec.controller.controller_type, spec.controller.trajectory


class RunsInterrupted(Interrupted):
    """A signal stopped :func:`run_batch`: ``finished`` of ``total`` runs had ended (scored or failed)."""

    def __init__(self, signum: int, finished: int, total: int, elapsed_s: float) -> None:
        super().__init__(signum)
        self.finished, self.total = finished, total
        self.args = (f"batch interrupted by {self.name} after {elapsed_s:.1f} s; finished {finished} of {total} "
                     f"run(s), the {total - finished} others stopped unfinished (not scored)",)


def run_batch(specs: Sequence[RunSpec], say: Callable[[str], None],
              progress: Callable[[int, int], None] | None = None) -> tuple[list[RunSummary], list[str]]:
    """Every run of ``specs`` on the batch engine, in order: (summaries, failure messages).

    The runs of a law without a compiled kernel go through the in-process engine, and
    ``say`` gets one line per such law. ``progress(runs done, steps done)`` follows every
    run. A signal stops the runs at once and raises :class:`RunsInterrupted` (the runs
    that ended are counted; none that did not is reported)."""
    from arm_controller.engines import batch

    started = _time.perf_counter()
    reasons = {_cell(spec): batch.unsupported(spec.controller) for spec in specs}
    for reason in dict.fromkeys(r for r in reasons.values() if r is not None):
        say(f"batch engine: {reason}; its runs go through the in-process engine")
    compiled = [s for s in specs if reasons[_cell(s)] is None]
    local = {"runs": 0, "steps": 0}  # in-process runs done
    compiled_done = [0, 0]

    def compiled_progress(runs: int, steps: int) -> None:
        compiled_done[:] = [runs, steps]
        if progress is not None:
            progress(runs + local["runs"], steps + local["steps"])

    outcomes = iter(batch.run_batch([batch.Job(s.plant, s.controller) for s in compiled], chunk=budget.BATCH_CHUNK,
                                    progress=compiled_progress))
    summaries: list[RunSummary] = []
    failures: list[str] = []
    try:
        for spec in specs:
            if reasons[_cell(spec)] is not None:
                try:
                    summaries.append(_inprocess(spec, None))
                except RunFailed as exc:
                    failures.append(str(exc))
                local["runs"] += 1
                local["steps"] += spec.plant.steps
                compiled_progress(*compiled_done)
                continue
            outcome = next(outcomes)
            if outcome.scores is None:
                failures.append(outcome.error or "failed")
                continue
            summaries.append(RunSummary(
                controller=spec.controller.controller_type, trajectory=spec.controller.trajectory, engine=BATCH,
                seed=spec.plant.seed, duration_s=spec.plant.duration, steps=outcome.steps, scores=outcome.scores,
                wall_s=outcome.wall_s))
    except Interrupted as exc:
        ended = len(summaries) + len(failures)
        if isinstance(exc, batch.BatchInterrupted):
            ended += len(exc.finished)  # those of the chunk cut short that had ended
        raise RunsInterrupted(exc.signum, ended, len(specs), _time.perf_counter() - started) from exc
    return summaries, failures
