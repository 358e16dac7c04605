"""Finding recorded runs and what they were: bags on the command line, their run parameters.

A command-line argument is a bag (a directory with ``metadata.yaml`` or an ``.mcap``)
or a directory of bags (``runs/<date-time>/``: its subdirectories that are bags).

What a run was (controller, trajectory, seed, duration) comes, in this order, from

1. the effective parameter files the graph wrote beside the bag,
   ``<run-dir>/params/<name>-{controller,plant}.yaml`` for the bag ``<run-dir>/<name>/``;
2. the bag's directory name ``<controller>-<trajectory>``;
3. the reference recorded in the bag, matched against the registered trajectories.

:func:`load_run` reads a bag with :func:`arm_controller.bag.read_run` and fills in what
the bag itself does not hold. Every problem is a :class:`~arm_controller.bag.BagError`
whose message is one line naming the file and what is missing.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_controller.bag import BagError, read_run
from arm_controller.bagwrite import STATE_TOPIC
from arm_controller.config import CONTROLLER_TYPES
from arm_controller.engine import RunResult
from arm_controller.trajectories import TRAJECTORIES, make_reference

UNKNOWN = "unknown"
# Samples compared when identifying a trajectory by its recorded reference.
_MATCH_SAMPLES = 200
_MATCH_TOLERANCE = 1e-9  # rad; the recorded reference is the sampled one, to the bit


def is_bag(path: Path) -> bool:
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
    source: str  # "params file", "bag name", "recorded reference" or "unknown"
    controller_params: dict[str, Any] | None = None
    plant_params: dict[str, Any] | None = None

    @property
    def known(self) -> bool:
        return self.trajectory != UNKNOWN


def params_path(bag: Path, node: str) -> Path:
    """``<run-dir>/params/<name>-<node>.yaml`` for the bag ``<run-dir>/<name>``."""
    return bag.parent / "params" / f"{bag.name}-{node}.yaml"


def _read_params(path: Path, node: str) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text())
        section = data[node]["ros__parameters"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        raise BagError(f"{path}: unreadable run parameter file (expected '{node}: ros__parameters: ...')") from None
    if not isinstance(section, dict):
        raise BagError(f"{path}: unreadable run parameter file (expected '{node}: ros__parameters: ...')")
    return section


def name_parts(name: str) -> tuple[str, str] | None:
    """(controller, trajectory) of a bag named ``<controller>-<trajectory>``, if it is one."""
    for controller in CONTROLLER_TYPES:
        prefix = controller + "-"
        if name.startswith(prefix) and name[len(prefix):] in TRAJECTORIES:
            return controller, name[len(prefix):]
    return None


def match_trajectory(time: np.ndarray[Any, Any], reference_position: np.ndarray[Any, Any]) -> str | None:
    """The registered trajectory whose samples equal the recorded reference, if one does."""
    n = min(len(time), _MATCH_SAMPLES)
    if n == 0:
        return None
    idx = np.unique(np.linspace(0, len(time) - 1, n).astype(int))
    for name in TRAJECTORIES:
        ref = make_reference(name)
        sampled = np.array([ref.sample(float(time[i])).position for i in idx])
        if np.all(np.abs(sampled - reference_position[idx]) <= _MATCH_TOLERANCE):
            return name
    return None


def run_info(bag: Path, result: RunResult | None = None) -> RunInfo:
    """What the run in ``bag`` was (see the module docstring for the order of sources)."""
    controller_params = _read_params(params_path(bag, "controller"), "controller")
    plant_params = _read_params(params_path(bag, "plant"), "plant")
    seed = int(plant_params.get("seed", -1)) if plant_params else -1
    duration = float(plant_params["duration"]) if plant_params and "duration" in plant_params else None
    controller = result.controller if result is not None and result.controller else ""
    if controller_params and "trajectory" in controller_params:
        return RunInfo(str(controller_params.get("controller_type", controller)), str(controller_params["trajectory"]),
                       seed, duration, "params file", controller_params, plant_params)
    parts = name_parts(bag.name)
    if parts is not None:
        return RunInfo(controller or parts[0], parts[1], seed, duration, "bag name", controller_params, plant_params)
    if result is not None:
        found = match_trajectory(result.time, result.signals["reference_position"])
        if found is not None:
            return RunInfo(controller, found, seed, duration, "recorded reference", controller_params, plant_params)
    return RunInfo(controller or UNKNOWN, UNKNOWN, seed, duration, UNKNOWN, controller_params, plant_params)


def unknown_trajectory_note(bag: Path) -> str:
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
    """Messages per topic as metadata.yaml lists them (empty when it cannot be read)."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {
            str(t["topic_metadata"]["name"]): int(t["message_count"]) for t in info["topics_with_message_count"]
        }
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return {}


def load_run(bag: Path, min_samples: int = 2) -> tuple[RunResult, RunInfo]:
    """The run in ``bag`` with its trajectory and seed filled in from :func:`run_info`."""
    bag = Path(bag)
    check_files(bag)
    listed = listed_message_counts(bag)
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
        raise BagError(f"{bag}: {result.steps} {STATE_TOPIC} message(s) in the bag; at least {min_samples} needed")
    info = run_info(bag, result)
    result.trajectory = info.trajectory
    result.seed = info.seed
    if not result.controller:
        result.controller = info.controller
    return result, info


def duration_of(result: RunResult, info: RunInfo) -> float:
    """The run's length [s]: from its parameters, else samples x dt."""
    if info.duration_s is not None and math.isfinite(info.duration_s):
        return info.duration_s
    return round(result.steps * result.dt, 9)
