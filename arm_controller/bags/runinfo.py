"""Finding recorded runs and what they were: bags on the command line, their run parameters.

A command-line argument is a bag (a directory with ``metadata.yaml`` or an ``.mcap``)
or a directory of bags (``runs/<date-time>/``: its subdirectories that are bags).

What a run was comes from what the bag recorded: the controller from the
``ControllerState.controller_type`` field, the trajectory from the recorded reference
matched against the registered trajectories, controller / trajectory / seed / duration
from the run status in the bag's ``custom_data`` (:mod:`arm_controller.bags.runstatus`).
The names around the bag are claims checked against that content: the effective
parameter files beside it (``<run-dir>/params/<name>-{controller,plant,recorder}.yaml``,
the only source for old bags) and its directory name ``<controller>-<trajectory>``. A
claim that disagrees with the content (or with another claim) is an error naming both,
never a relabel. When the reference matches no registered trajectory (e.g. a realtime
run referenced to its first sample), the claims name it, in the order status, params,
name.

How the run ended (:func:`effective_status`): the bag's status, checked against its
content (a "complete" run holds exactly its planned steps, one per stamp); a bag
without one (older bags) is complete when its parameter files plan exactly the steps
it holds, else ``unknown``. A bag holding more states than planned or repeated stamps
(cross-talk: two graphs on one ROS domain) is refused whatever ``partial`` says.

:func:`load_run` reads a bag with :func:`arm_controller.bags.read.read_run`; by default it
takes only complete runs. Every problem is a :class:`~arm_controller.bags.read.BagError`
whose message is one line naming the file and what is wrong.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_controller.bags.read import BagError, read_metadata, read_run, run_topic_names
from arm_controller.bags.runstatus import read_status
from arm_controller.controllers import registry
from arm_controller.result import COMPLETE, FAILED, RunResult, RunStatus
from arm_controller.result import UNKNOWN as UNKNOWN_STATUS
from arm_controller.trajectories import TRAJECTORIES, make_reference
from arm_controller.wire import CONTROLLER_STATE as STATE_TOPIC
from arm_sim import safe_yaml
from arm_sim.params import ConfigError, node_sections

UNKNOWN = "unknown"
# Samples compared when identifying a trajectory by its recorded reference.
_MATCH_SAMPLES = 200
_MATCH_TOLERANCE = 1e-9  # rad; the recorded reference is the sampled one, to the bit


def is_bag(path: Path) -> bool:
    """True when ``path`` is a bag directory (metadata.yaml or MCAP files in it)."""
    return path.is_dir() and ((path / "metadata.yaml").is_file() or any(path.glob("*.mcap")))


def expand_bags(arguments: Iterable[str | Path]) -> list[Path]:
    """Bags named by ``arguments`` (bags or directories of bags), in argument order,
    the bags of one directory sorted by name. Raises BagError for a path that is
    neither."""
    bags: list[Path] = []
    for argument in arguments:
        path = Path(argument)
        if not path.exists():
            raise BagError(f"{path}: no such bag or directory")
        if is_bag(path):
            bags.append(path)
            continue
        if not path.is_dir():
            raise BagError(f"{path}: not a bag (a rosbag2 bag is a directory with metadata.yaml and .mcap files)")
        inner = sorted(p for p in path.iterdir() if is_bag(p))
        if not inner:
            raise BagError(f"{path}: no bag here (no metadata.yaml or .mcap in it or in its subdirectories)")
        bags.extend(inner)
    return list(dict.fromkeys(bags))


@dataclass(frozen=True)
class RunInfo:
    """What a recorded run was; ``source`` says where the trajectory came from."""

    controller: str
    trajectory: str
    seed: int
    duration_s: float | None
    source: str  # "recorded reference", "run status", "params file", "bag name" or "unknown"
    controller_params: dict[str, Any] | None = None
    plant_params: dict[str, Any] | None = None
    status: RunStatus | None = None  # how the run ended (effective_status), set by load_run

    @property
    def known(self) -> bool:
        """True unless the trajectory is unknown."""
        return self.trajectory != UNKNOWN


def params_path(bag: Path, node: str) -> Path:
    """``<run-dir>/params/<name>-<node>.yaml`` for the bag ``<run-dir>/<name>``."""
    return bag.parent / "params" / f"{bag.name}-{node}.yaml"


def _read_params(path: Path, node: str) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        data = safe_yaml.load(path.read_text())
        keys = [node] if node in data else node_sections(data, node)  # a namespaced run: /ns/<node>
        section = data[keys[0]]["ros__parameters"]
    except safe_yaml.RefusedYamlError as exc:
        raise BagError(f"{path}: refused: {exc}") from None
    except (OSError, yaml.YAMLError, KeyError, TypeError, IndexError, ConfigError):
        raise BagError(f"{path}: unreadable run parameter file (expected '{node}: ros__parameters: ...')") from None
    if not isinstance(section, dict):
        raise BagError(f"{path}: unreadable run parameter file (expected '{node}: ros__parameters: ...')")
    return section


def name_parts(name: str) -> tuple[str, str] | None:
    """(controller, trajectory) of a bag named ``<controller>-<trajectory>``, if it is one."""
    for controller in registry.names():  # every registered name; none is imported
        prefix = controller + "-"
        if name.startswith(prefix) and name[len(prefix):] in TRAJECTORIES:
            return controller, name[len(prefix):]
    return None


def match_trajectory(time: np.ndarray[Any, Any], reference_position: np.ndarray[Any, Any]) -> str | None:
    """The registered trajectory whose samples equal the recorded reference, if exactly one does
    (a very short run may fit several: then the content does not say)."""
    n = min(len(time), _MATCH_SAMPLES)
    if n == 0:
        return None
    idx = np.unique(np.linspace(0, len(time) - 1, n).astype(int))
    joints = reference_position.shape[1]  # the run's arm: the paper's formulas extended per joint
    found = []
    for name in TRAJECTORIES:
        ref = make_reference(name, joints)
        sampled = np.array([ref.sample(float(time[i])).position for i in idx])
        if np.all(np.abs(sampled - reference_position[idx]) <= _MATCH_TOLERANCE):
            found.append(name)
    return found[0] if len(found) == 1 else None


def _agree(bag: Path, what: str, truth: tuple[str, Any] | None, claims: list[tuple[str, Any]]) -> Any:
    """The value of ``what``: the content's (``truth``), else the first claim; a claim that
    disagrees is a BagError naming both."""
    known = truth if truth is not None else (claims[0] if claims else None)
    if known is None:
        return None
    for source, value in claims:
        if value != known[1]:
            raise BagError(f"{bag}: {source} says {what} {value!r}, {known[0]} says {known[1]!r}; "
                           "refusing to relabel the run (rename the bag or fix the file)")
    return known[1]


def run_info(bag: Path, result: RunResult | None = None) -> RunInfo:
    """What the run in ``bag`` was (see the module docstring); BagError when claims disagree."""
    status = read_status(bag)
    controller_params = _read_params(params_path(bag, "controller"), "controller")
    plant_params = _read_params(params_path(bag, "plant"), "plant")
    parts = name_parts(bag.name)
    status_src, params_src, name_src = "the run status in the bag", f"{params_path(bag, '*')}", "the bag name"
    # What each source claims (None: it says nothing), checked against the content.
    def claims(from_status: Any, key: str, params: dict[str, Any] | None, convert: Any,
               from_name: Any) -> list[tuple[str, Any]]:
        from_params = convert(params[key]) if params and key in params else None
        pairs = ((status_src, from_status), (params_src, from_params), (name_src, from_name))
        return [(source, value) for source, value in pairs if value is not None]

    # Controller: the recorded controller_type field.
    recorded = result.controller if result is not None and result.controller else ""
    truth = ("the recorded controller_type", recorded) if recorded else None
    controller = _agree(bag, "controller", truth, claims(
        status.controller or None if status else None, "controller_type", controller_params, str,
        parts[0] if parts else None)) or UNKNOWN
    # Trajectory: the recorded reference.
    matched = match_trajectory(result.time, result.signals["reference_position"]) if result is not None else None
    trajectory_claims = claims(status.trajectory or None if status else None, "trajectory", controller_params, str,
                               parts[1] if parts else None)
    truth = ("the recorded reference", matched) if matched is not None else None
    trajectory = _agree(bag, "trajectory", truth, trajectory_claims)
    source = (truth or (trajectory_claims[0] if trajectory_claims else ("unknown", None)))[0]
    source = {"the recorded reference": "recorded reference", status_src: "run status", params_src: "params file",
              name_src: "bag name"}.get(source, UNKNOWN)
    # Seed and planned duration: the run status, the plant's parameter file.
    seed = _agree(bag, "seed", None, claims(status.seed if status is not None and status.seed >= 0 else None,
                                            "seed", plant_params, int, None))
    duration = status.duration_s if status is not None and status.duration_s else None
    if duration is None and plant_params and "duration" in plant_params:
        duration = float(plant_params["duration"])
    return RunInfo(controller, trajectory or UNKNOWN, -1 if seed is None else int(seed), duration, source,
                   controller_params, plant_params)


def planned_steps(bag: Path, status: RunStatus | None) -> int:
    """Steps the run planned: from its status, else the recorder's parameter file (0: unknown)."""
    if status is not None and status.planned_steps:
        return status.planned_steps
    recorder = _read_params(params_path(bag, "recorder"), "recorder")
    try:
        return int(recorder.get("expected_steps", 0)) if recorder else 0
    except (TypeError, ValueError):
        return 0


def effective_status(bag: Path, result: RunResult, info: RunInfo | None = None) -> RunStatus:
    """How the run in ``bag`` ended, its recorded status checked against what it holds.

    Raises BagError for a bag polluted by cross-talk (more states than planned, or
    repeated stamps)."""
    status = read_status(bag)
    planned = planned_steps(bag, status)
    steps = result.steps
    stamps = np.round(result.time * 1e9).astype(np.int64)
    repeated = int(np.count_nonzero(np.diff(stamps) <= 0)) if steps > 1 else 0
    if repeated or (planned and steps > planned):
        raise BagError(
            f"{bag}: polluted: {steps} {STATE_TOPIC} messages for {planned or 'an unknown number of'} planned "
            f"steps, {repeated} repeated stamp(s) (another graph on the same ROS domain?); not scored"
        )
    last = float(result.time[-1]) if steps else math.nan
    if status is None:
        base = RunStatus(UNKNOWN_STATUS, last, planned, steps,
                         detail="no run status in the bag (recorded before run statuses, or by another recorder)",
                         controller=info.controller if info else "", trajectory=info.trajectory if info else "",
                         seed=info.seed if info else -1, duration_s=info.duration_s if info else None)
        if planned and steps == planned:
            return base.with_(status=COMPLETE, detail="no run status in the bag; every planned step recorded")
        return base
    if not math.isfinite(status.time_s):
        status = status.with_(time_s=last)
    if status.complete and (steps != status.recorded_steps or (planned and steps != planned)):
        return status.with_(status=FAILED, time_s=last, recorded_steps=steps, detail=(
            f"marked complete, but the bag holds {steps} of {planned or status.recorded_steps} steps"))
    if steps != status.recorded_steps:
        status = status.with_(recorded_steps=steps)
    return status


def unknown_trajectory_note(bag: Path) -> str:
    """The note printed for a bag whose trajectory cannot be told."""
    return (
        f"{bag}: trajectory unknown (no {params_path(bag, 'controller')}, the bag name is not "
        f"<controller>-<trajectory>, and the recorded reference matches none of {', '.join(TRAJECTORIES)}); "
        "scored against the recorded reference, without the paper's values"
    )


MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_files(bag: Path) -> None:
    """What a bag directory must hold, checked before reading: metadata.yaml, and each
    .mcap ending with the MCAP magic (a file cut short does not)."""
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag (a rosbag2 bag is a directory with metadata.yaml and .mcap files)")
    mcaps = sorted(bag.glob("*.mcap"))
    if not (bag / "metadata.yaml").is_file():
        hint = " (the recorder did not close the bag?)" if mcaps else ""
        raise BagError(f"{bag}: no metadata.yaml{hint}")
    read_metadata(bag)  # a refused or unreadable metadata.yaml: named before anything parses it
    for mcap in mcaps:
        try:
            with mcap.open("rb") as stream:
                size = stream.seek(0, 2)
                stream.seek(max(0, size - len(MCAP_MAGIC)))
                tail = stream.read()
        except OSError as exc:
            raise BagError(f"{mcap}: cannot be read ({exc.strerror})") from None
        if tail != MCAP_MAGIC:
            raise BagError(f"{mcap}: truncated: the file does not end with the MCAP magic (cut short?)")


def listed_message_counts(bag: Path) -> dict[str, int]:
    """Messages per topic as metadata.yaml lists them (empty when it cannot be read), the run's
    topics by their run names whatever the namespace (BagError for two namespaces)."""
    info = read_metadata(bag, lenient=True)  # BagError for a refused one
    try:
        counts = {
            str(t["topic_metadata"]["name"]): int(t["message_count"]) for t in info["topics_with_message_count"]
        } if info is not None else {}
    except (KeyError, TypeError, ValueError):
        return {}
    names = run_topic_names(counts, bag)  # a namespaced run's topics under their run names
    return {names.get(name, name): count for name, count in counts.items()}


def load_run(bag: Path, min_samples: int = 2, partial: bool = False) -> tuple[RunResult, RunInfo]:
    """The run in ``bag`` with its trajectory and seed filled in from :func:`run_info`,
    ``info.status`` its :func:`effective_status`. Only a complete run unless ``partial``."""
    bag = Path(bag)
    check_files(bag)
    listed = listed_message_counts(bag)
    if listed.get(STATE_TOPIC, 0) < min_samples and read_status(bag) is not None:
        # A run that ended before its steps were recorded (the recorder adds a topic with its
        # first message): nothing to score, and the line says how the run ended.
        raise BagError(_too_short(bag, listed.get(STATE_TOPIC, 0), min_samples))
    if listed and STATE_TOPIC not in listed:
        # Checked here: with no matching connection rosbags yields every message, which
        # read_run reports as a corrupt bag.
        raise BagError(
            f"{bag}: no {STATE_TOPIC} topic (it has {', '.join(sorted(listed))}): not a run recorded by arm_controller"
        )
    try:
        result = read_run(bag)
    except BagError:
        raise
    except Exception as exc:  # a decoder's own error: still one line naming the file
        raise BagError(f"{bag}: unreadable bag ({exc.__class__.__name__}: {exc})") from None
    expected = listed.get(STATE_TOPIC)
    if expected is not None and result.steps < expected:
        raise BagError(
            f"{bag}: truncated: metadata.yaml lists {expected} {STATE_TOPIC} messages, the bag holds {result.steps}"
        )
    if result.steps < min_samples:
        raise BagError(_too_short(bag, result.steps, min_samples))
    info = run_info(bag, result)
    status = effective_status(bag, result, info)
    if not partial and not status.complete:
        raise BagError(f"{bag}: not a complete run: {status.summary()} (--partial takes it anyway)")
    info = dataclasses.replace(info, status=status)
    result.trajectory = info.trajectory
    result.seed = info.seed
    if not result.controller:
        result.controller = info.controller
    return result, info


def _too_short(bag: Path, steps: int, min_samples: int) -> str:
    """The line for a bag with fewer than ``min_samples`` steps, naming its run status if it has one."""
    status = read_status(bag)
    ended = f"{status.summary()}; " if status is not None else ""
    return f"{bag}: {ended}{steps} {STATE_TOPIC} message(s) in the bag; at least {min_samples} needed to score"


def duration_of(result: RunResult, info: RunInfo) -> float:
    """The run's length [s]: the planned one for a complete run, else samples x dt (what was recorded)."""
    complete = info.status is None or info.status.complete
    if complete and info.duration_s is not None and math.isfinite(info.duration_s):
        return info.duration_s
    return round(result.steps * result.dt, 9)
