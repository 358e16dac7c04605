"""Choosing an arm: a shipped arm's name or a URDF path, read once, checked, and what the run can do with it.

ROS-free. ``arm-experiment --arm NAME|PATH.urdf`` and the plant node's ``urdf`` /
``robot_description`` parameters come here:

- :func:`resolve`: ``two_link`` (the default, the paper's arm) is ``urdf/two_link.urdf``
  of the package (the source tree, else ``share/arm_controller/urdf/``, where the package
  installs it); a value ending in ``.urdf`` or holding a ``/`` is a path;
- :func:`load` / :func:`from_description`: the URDF read by Pinocchio into an :class:`Arm`,
  its dynamics (:class:`~arm_sim.chain.Chain`) and its links (:class:`~arm_sim.links.LinkFrames`,
  for /tf); a URDF that is not a serial chain of revolute joints with finite, positive
  inertias is one line naming the joint or link (:class:`~arm_sim.chain.UrdfError`);
- :func:`check_joint_names`: the joint names of a gains or parameter file must be the URDF's,
  in the chain's order;
- :func:`check_runnable`: what the plant and the laws can run today. Until the laws take
  any number of joints (issue "One source of math"), the plant and the laws compute the
  paper's closed form (:mod:`arm_sim.dynamics`), so an arm runs only when it has two
  joints, and an arm chosen explicitly only when its dynamics are that closed form with
  the configured model parameters (``model.yaml``); any other is refused with one line,
  never simulated as the paper's arm. The default arm stands for the paper's arm as the
  model parameters configure it (``--set plant.m1=...`` is honoured as before).

Every error is a :class:`~arm_sim.params.ConfigError` naming the option or parameter
given (``--arm``, ``urdf``): one line, exit status 2 in the tools.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm_sim import chain
from arm_sim import model as sim_model
from arm_sim.chain import Chain, UrdfError
from arm_sim.dynamics import ArmParameters
from arm_sim.links import LinkFrames, frames_from_model
from arm_sim.params import ConfigError, param

__all__ = ["DEFAULT_ARM", "LAW_JOINTS", "Arm", "ArmConfig", "check_joint_names", "check_runnable", "from_config",
           "from_description", "load", "plant_arm", "resolve", "shipped", "urdf_dir"]

PACKAGE = "arm_controller"
DEFAULT_ARM = "two_link"  # the paper's arm (Table 1)
LAW_JOINTS = 2  # the joint count the laws, the plant and the engines serve until "One source of math" lands
_CHECK_STATES = 25  # states on which a URDF's dynamics are compared with the closed form
_CHECK_TOLERANCE = 1e-9  # relative to the size of M and C q' + G (the URDF of Table 1 agrees to 1e-12)


@dataclass(frozen=True)
class Arm:
    """A URDF arm read and checked: its text (what ``robot_description`` carries), dynamics and links."""

    source: str  # the path it was read from, or where its text came from
    description: str  # the URDF XML
    chain: Chain
    links: LinkFrames
    model: Any = field(repr=False, compare=False)  # Pinocchio's Model of the URDF (the reference checks use it)

    @property
    def name(self) -> str:
        """The URDF's robot name."""
        return self.chain.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The moving joints, base to tip."""
        return self.chain.joint_names


@dataclass(frozen=True)
class ArmConfig:
    """Which arm a node simulates or shows: the plant node's parameters ``urdf`` and ``robot_description``."""

    urdf: str = field(default=DEFAULT_ARM, metadata=param(
        "The arm: a shipped arm's name (urdf/NAME.urdf, installed to share/arm_controller/urdf) or a path to a "
        ".urdf file; its joint names are the plant's"))
    robot_description: str = field(default="", metadata=param(
        "The arm's URDF itself, as robot_state_publisher takes it ('': read the file urdf names); given, "
        "it is used instead of urdf"))


def urdf_dir() -> Path:
    """The shipped URDFs: the source tree's ``urdf/``, else ``share/arm_controller/urdf``."""
    source = Path(__file__).resolve().parent.parent / "urdf"
    if source.is_dir():
        return source
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(PACKAGE)) / "urdf"


def shipped() -> list[str]:
    """The names of the shipped arms (``urdf/<name>.urdf``)."""
    try:
        return sorted(p.stem for p in urdf_dir().glob("*.urdf"))
    except (LookupError, OSError):  # neither the source tree nor an installed package
        return []


def resolve(spec: str, key: str = "--arm") -> Path:
    """The URDF file ``spec`` names: a shipped arm's name, or a path (ending in ``.urdf`` or holding a ``/``)."""
    text = spec.strip()
    names = shipped()
    allowed = f"a shipped arm ({', '.join(names) or 'none installed'}) or a path to a .urdf file"
    if not text:
        raise ConfigError(key, f"got an empty value; expected {allowed}")
    if text.endswith(".urdf") or "/" in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise ConfigError(key, f"{path}: no such file; expected {allowed}")
        return path
    if text not in names:
        raise ConfigError(key, f"got {text!r}; expected {allowed}")
    return urdf_dir() / f"{text}.urdf"


def from_description(description: str, source: str, key: str = "urdf") -> Arm:
    """The :class:`Arm` of URDF text ``description`` (``source`` names it); ConfigError naming ``key``."""
    try:
        model = chain.model_from_urdf(description, source)
        return Arm(source=source, description=description, chain=chain.chain_from_model(model, source),
                   links=frames_from_model(model, source), model=model)
    except UrdfError as exc:
        raise ConfigError(key, exc.message) from None


def load(spec: str, key: str = "--arm") -> Arm:
    """The arm ``spec`` names (:func:`resolve`), read and checked; ConfigError naming ``key``."""
    path = resolve(spec, key)
    try:
        text = chain.read_urdf(path)
    except UrdfError as exc:
        raise ConfigError(key, exc.message) from None
    return from_description(text, str(path), key)


def from_config(config: ArmConfig) -> Arm:
    """The arm of a node's :class:`ArmConfig`: its ``robot_description`` when given, else the file ``urdf`` names."""
    if config.robot_description.strip():
        return from_description(config.robot_description, "URDF text", "robot_description")
    return load(config.urdf, "urdf")


def plant_arm(config: ArmConfig, model: ArmParameters, given: Collection[str]) -> Arm:
    """The arm a plant node simulates and shows, checked (:func:`check_runnable`).

    ``given``: the parameters the node was given. Neither ``urdf`` nor ``robot_description``
    given, the arm is the model's ``model_urdf`` when set (the arm the plant computes, any
    number of joints), else the default (the paper's arm as the model parameters configure
    it, not compared with the URDF); given, :func:`from_config`'s, which must be the model."""
    explicit = "urdf" in given or "robot_description" in given
    if not explicit and model.model_urdf:
        return load(str(sim_model.urdf_path(model.model_urdf)), "model_urdf")
    arm = from_config(config)
    check_runnable(arm, model, "robot_description" if config.robot_description.strip() else "urdf",
                   dynamics=explicit)
    return arm


def check_joint_names(arm: Arm, names: Sequence[str], key: str = "joint_names", source: str = "") -> None:
    """ConfigError unless ``names`` (a gains or parameter file's) are the arm's joints, in chain order."""
    if tuple(names) != arm.joint_names:
        raise ConfigError(key, f"got {list(names)}; the arm {arm.source} has the joints {list(arm.joint_names)} "
                               "(base to tip): use those names, in that order", source)


def check_runnable(arm: Arm, model: ArmParameters, key: str = "--arm", dynamics: bool = True) -> None:
    """ConfigError unless the plant and the laws can run ``arm`` as it is (see the module docstring).

    ``model``: the nominal model the plant and the laws compute (``model.yaml``, Table 1). The
    URDF's M and C q' + G are Pinocchio's (CRBA, nonlinear effects; our compiled chain agrees
    with them to 1e-10, test_chain.py): no compiled code is loaded for the check, so a node
    that only checks an arm starts as fast as before. ``dynamics`` False checks the joint count
    only: for the default arm, which stands for the paper's arm as ``model.yaml`` (and
    ``--set plant.m1=...``) configures it. When the model is this very URDF (``model_urdf``,
    :mod:`arm_sim.model`), the plant and the laws compute its chain: any number of joints runs."""
    if model.model_urdf:
        urdf = sim_model.urdf_path(model.model_urdf)
        if _same_file(urdf, Path(arm.source)):
            return
        raise ConfigError(key, f"{arm.source}: the plant and the laws compute the model's arm, model_urdf "
                               f"{model.model_urdf!r} ({urdf}, model.yaml): the arm must be that URDF (or leave "
                               f"{key} unset to take it)")
    n = arm.chain.n_joints
    if n != LAW_JOINTS:
        raise ConfigError(key, f"{arm.source}: the arm has {n} joints; the plant and the control laws simulate "
                               f"{LAW_JOINTS}-joint arms only while the model is the paper's closed form: set "
                               "model_urdf (model.yaml) to this URDF to simulate it (docs/arms.md)")
    if not dynamics:
        return
    import pinocchio as pin

    from arm_sim.dynamics import coriolis, gravity, mass_matrix

    closed = model.scaled(1.0)
    data = arm.model.createData()
    rng = np.random.default_rng(0)
    for _ in range(_CHECK_STATES):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)
        config = _configuration(arm.model, q)
        ours_m = np.array(pin.crba(arm.model, data, config))
        ours_m = np.triu(ours_m) + np.triu(ours_m, 1).T  # CRBA fills the upper triangle
        ours_n = np.array(pin.nonLinearEffects(arm.model, data, config, qd))
        their_m = mass_matrix(closed, q)
        their_n = coriolis(closed, q, qd) @ qd + gravity(closed, q)
        scale = max(1.0, float(np.max(np.abs(their_m))), float(np.max(np.abs(their_n))))
        worst = max(float(np.max(np.abs(ours_m - their_m))), float(np.max(np.abs(ours_n - their_n))))
        if worst > _CHECK_TOLERANCE * scale:
            raise ConfigError(key, f"{arm.source}: its dynamics differ from the paper's two-link model the plant "
                                   f"and the laws compute (model.yaml: m1, l1, lc1, i1, ...; by up to {worst:.3g} "
                                   "in M or C q' + G); until they take any arm (issue 'One source of math') a "
                                   "2-joint URDF must be that model")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or a.samefile(b)
    except OSError:
        return False


def _configuration(model: Any, q: Any) -> Any:
    """Pinocchio's configuration of joint angles ``q``: a continuous joint is (cos q, sin q) there."""
    out: list[float] = []
    for joint, angle in zip(list(model.joints)[1:], q, strict=True):
        out += [float(np.cos(angle)), float(np.sin(angle))] if joint.nq == 2 else [float(angle)]
    return np.array(out)
