"""A controller fed with the joint states of a bag (used by ``arm-replay``, :mod:`arm_controller.cli.replay`)."""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError

from arm_controller import wire
from arm_controller.bags.read import BagError, check_yaml, run_topic_names
from arm_controller.bags.runinfo import RunInfo, is_bag, load_run, match_trajectory
from arm_controller.bags.write import RunBagWriter
from arm_controller.controllers import registry
from arm_controller.controllers.base import law_failure, law_raised, output_problem
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines.inprocess import RunFailed, log_traceback
from arm_controller.errors import describe_os_error
from arm_controller.paths import config_dir
from arm_controller.safety import joint_order
from arm_controller.trajectories import TRAJECTORIES, make_reference
from arm_sim import params
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError

PROG = "arm-replay"


@dataclass
class Recorded:
    """What replay needs from a bag."""

    joint_raw: list[tuple[int, bytes]]  # (stamp, CDR) of /joint_states, as recorded
    joint_names: list[list[str]]
    positions: list[tuple[float, ...]]
    joint_qos: list[Any]  # offered QoS profiles of /joint_states
    commands: dict[int, tuple[float, ...]]  # stamp -> recorded effort command
    command_source: str | None  # the topic the recorded commands came from
    controller: str  # recorded controller type ("" if unknown)
    reference: tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]] | None  # (t, qd) recorded
    described: bool = False  # the bag records the arm (/robot_description): its /joint_states name its joints


def read_recorded(bag: Path) -> Recorded:
    """The joint states (and recorded commands) of ``bag``; BagError when it has none."""
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    if not is_bag(bag):
        raise BagError(f"{bag}: not a bag (no metadata.yaml or .mcap in it)")
    joints: list[tuple[int, bytes]] = []
    names: list[list[str]] = []
    positions: list[tuple[float, ...]] = []
    commands: dict[int, tuple[float, ...]] = {}
    state_efforts: dict[int, tuple[float, ...]] = {}
    ref_t: list[float] = []
    ref_q: list[tuple[float, ...]] = []
    controller = ""
    qos: list[Any] = []
    check_yaml(bag)  # refused (aliases, duplicate keys) before rosbags parses it
    try:
        with AnyReader([bag]) as reader:
            topics = run_topic_names((c.topic for c in reader.connections), bag)  # any one namespace
            conns = [c for c in reader.connections if topics.get(c.topic) in wire.LOCKSTEP_TOPICS]
            described = any(c.topic.endswith(wire.ROBOT_DESCRIPTION) for c in reader.connections)  # any namespace
            for conn in conns:
                if topics[conn.topic] == wire.JOINT_STATES:
                    qos = list(getattr(conn.ext, "offered_qos_profiles", []) or [])
            for conn, stamp, raw in reader.messages(connections=conns):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                topic = topics[conn.topic]
                if topic == wire.JOINT_STATES:
                    joints.append((stamp, bytes(raw)))
                    names.append(list(msg.name))
                    positions.append(tuple(float(x) for x in msg.position))
                elif topic == wire.COMMANDS:
                    commands[stamp] = tuple(float(x) for x in msg.effort)
                else:
                    state_efforts[stamp] = tuple(float(x) for x in msg.effort)
                    controller = controller or str(msg.controller_type)
                    ref_t.append(stamp * 1e-9)
                    ref_q.append(tuple(float(x) for x in msg.reference_position))
    except BagError:
        raise
    except (AnyReaderError, OSError) as exc:
        raise BagError(f"{bag}: not a readable rosbag2 bag ({exc})") from None
    except Exception as exc:  # truncated or corrupt data, whatever the decoder raises
        raise BagError(f"{bag}: truncated or corrupt bag ({exc.__class__.__name__}: {exc})") from None
    if not joints:
        raise BagError(f"{bag}: no {wire.JOINT_STATES} messages (nothing to replay)")
    source = wire.COMMANDS if commands else (wire.CONTROLLER_STATE if state_efforts else None)
    reference = None
    if ref_q and len(ref_q[0]) >= 2 and all(len(r) == len(ref_q[0]) for r in ref_q):  # one value per joint
        reference = (np.array(ref_t), np.array(ref_q))
    return Recorded(joints, names, positions, qos, commands or state_efforts, source, controller, reference,
                    described)


def replay_config(controller_type: str, info: RunInfo, trajectory: str, config_file: Path | None
                  ) -> tuple[ControllerConfig, str]:
    """The configuration of the replayed controller (see the module docstring) and where it came from."""
    config_class = registry.get(controller_type, "--controller").config_class
    if config_file is not None:  # with the shared model.yaml beside it, as --config-dir reads a directory
        values = params.read_node_file(config_file, "controller", config_class, ArmParameters)
        source = str(config_file)
    elif info.controller_params is not None and info.controller_params.get("controller_type") == controller_type:
        values = dict(info.controller_params)
        source = "the run's controller parameters"
    else:
        path = registry.parameter_file(config_dir(), controller_type)
        values = params.read_node_file(path, "controller", config_class, ArmParameters, config_dir())
        source = str(path)
    values.setdefault("controller_type", controller_type)
    values["trajectory"] = trajectory
    return params.parse(config_class, values, source), source


@dataclass
class JointDifference:
    """Replayed minus recorded command of one joint [N m]."""

    max_abs: float
    rms: float


@dataclass
class ReplayReport:
    """What a replay did and how its commands compare with the recorded ones."""

    bag: Path
    output: Path
    controller: str
    trajectory: str
    replayed: int
    skipped: int
    compared: int  # states with a recorded command at the same stamp
    identical: int  # of those, commands bitwise equal on every joint
    differences: list[JointDifference]
    command_source: str | None
    recorded_controller: str

    def lines(self) -> list[str]:
        """The report as printed by ``arm-replay``."""
        out = [
            f"replayed {self.replayed} joint states of {self.bag} "
            f"(recorded controller {self.recorded_controller or 'unknown'}, trajectory {self.trajectory}) "
            f"through {self.controller}, open loop -> {self.output}",
        ]
        if self.skipped:
            out.append(f"skipped {self.skipped} state(s) the controller node would refuse (stamp order, NaN, size)")
        if self.command_source is None or not self.compared:
            out.append("no recorded commands to compare with")
            return out
        out.append(f"replayed - recorded command ({self.command_source}), over {self.compared} states, N m:")
        for j, d in enumerate(self.differences):
            out.append(f"  joint{j + 1}: max |diff| = {d.max_abs:.6g}, RMS = {d.rms:.6g}")
        verdict = "yes" if self.identical == self.compared else "no"
        out.append(f"identical (bitwise): {verdict} ({self.identical}/{self.compared} commands equal)")
        return out


def _trajectory(bag: Path, info: RunInfo, recorded: Recorded, given: str | None) -> str:
    """The run's trajectory: what the bag recorded; ``given`` only where it says nothing."""
    if given is not None and given not in TRAJECTORIES:
        raise ConfigError("--trajectory", f"got {given!r}; expected one of {', '.join(TRAJECTORIES)}")
    content = match_trajectory(*recorded.reference) if recorded.reference is not None else None
    known = content or (info.trajectory if info.known else None)
    if given is not None and known is not None and given != known:
        where = "the recorded reference" if content else f"the bag's {info.source}"
        raise ConfigError("--trajectory", f"got {given!r}, but {where} of {bag} is {known!r}; "
                                          "a replay follows the recorded run")
    trajectory = known or given
    if trajectory is None:
        raise ConfigError("--trajectory", f"the trajectory of {bag} is unknown; give one of {', '.join(TRAJECTORIES)}")
    return trajectory


def _output(bag: Path, controller_type: str, output: Path | None) -> Path:
    """The new bag's path, its parent created; ConfigError when it cannot be."""
    if output is None:
        output = bag.parent / "replay" / f"{bag.name}-{controller_type}"
    if output.exists() or output.is_symlink():
        raise ConfigError("--output", f"{output} exists already; choose another")
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("--output", f"cannot create {output}: {describe_os_error(exc)}") from None
    if not output.parent.is_dir():
        raise ConfigError("--output", f"cannot create {output}: {output.parent} is not a directory")
    return output


def replay(bag: Path, controller_type: str, output: Path | None = None, config_file: Path | None = None,
           trajectory: str | None = None, partial: bool = False) -> ReplayReport:
    """Replay ``bag`` through ``controller_type``; write ``output``; compare the commands."""
    bag = Path(bag)
    _result, info = load_run(bag, partial=partial)
    recorded = read_recorded(bag)
    trajectory = _trajectory(bag, info, recorded, trajectory)
    config, source = replay_config(controller_type, info, trajectory, config_file)
    _check_joints(bag, config, recorded, source)
    output = _output(bag, controller_type, output)

    try:
        with RunBagWriter(output) as writer:
            efforts, skipped = _write_replay(writer, bag, config, recorded)
            if info.status is not None:
                n = len(efforts)
                planned = n if info.status.complete else info.status.planned_steps
                distribution, version = registry.provenance(controller_type)
                writer.set_status(info.status.with_(controller=controller_type, trajectory=trajectory,
                                                    recorded_steps=n, planned_steps=planned,
                                                    law_distribution=distribution, law_version=version,
                                                    law_label=registry.label(controller_type)))
    except BaseException:
        shutil.rmtree(output, ignore_errors=True)  # it did not exist: leave nothing half-written
        raise
    return _compare(bag, output, config, recorded, efforts=efforts, skipped=skipped)


def _check_joints(bag: Path, config: ControllerConfig, recorded: Recorded, source: str) -> None:
    """ConfigError unless the law runs on the bag's arm: a bag that records its arm names its joints in
    /joint_states, and the law must have those (a bag from elsewhere may carry more, e.g. a gripper's)."""
    arm = next((n for n in recorded.joint_names if n), None)
    if not recorded.described or arm is None or sorted(arm) == sorted(config.joint_names):
        return
    raise ConfigError("joint_names", f"got {list(config.joint_names)}; the arm of {bag} has the joints {arm} "
                                     "(its /joint_states): give --config a parameter file for that arm "
                                     "(e.g. config/arms/<arm>/<law>.yaml)", source)


def _write_replay(writer: RunBagWriter, bag: Path, config: ControllerConfig,
                  recorded: Recorded) -> tuple[dict[int, tuple[float, ...]], int]:
    """The recorded joint states and the replayed commands and states; (efforts by stamp, skipped)."""
    controller_type = config.controller_type
    law = registry.make_controller(config)
    names = tuple(config.joint_names)
    n = len(names)
    term_count = n * len(law.term_names)
    output = writer.path
    reference = make_reference(config.trajectory, n)
    index: list[int] | None = None
    last: int | None = None
    skipped = 0
    efforts: dict[int, tuple[float, ...]] = {}
    writer.add_connection(wire.JOINT_STATES, offered_qos_profiles=recorded.joint_qos)
    writer.add_connection(wire.COMMANDS)
    writer.add_connection(wire.CONTROLLER_STATE)
    for (stamp, raw), msg_names, position in zip(
        recorded.joint_raw, recorded.joint_names, recorded.positions, strict=True
    ):
        writer.write_raw(wire.JOINT_STATES, stamp, raw)
        if last is not None and stamp <= last:
            skipped += 1
            continue
        if index is None:
            index = joint_order(msg_names, names, exact=False) if msg_names else list(range(n))
            if index is None:
                raise BagError(f"{bag}: joint names {msg_names} do not contain {list(names)}")
        if len(position) < n:
            skipped += 1
            continue
        q = tuple(position[i] for i in index)
        if not all(math.isfinite(x) for x in q):
            skipped += 1
            continue
        ref = reference.sample(stamp * 1e-9)
        try:
            out = law.step(stamp, q, ref)
        except Exception as exc:  # third-party code: one line, the traceback in a file
            where = log_traceback(exc, f"{controller_type}-replay", output.parent)
            raise RunFailed(f"{bag}: {law_raised(controller_type, stamp, exc)} (traceback in {where})") from None
        problem = output_problem(out, term_count, n)
        if problem is not None:
            raise RunFailed(f"{bag}: {law_failure(controller_type, stamp, problem)}")
        last = stamp
        writer.write_command(stamp, names, out.effort)
        writer.write_controller_state(
            stamp, controller_type=controller_type, step=len(efforts), names=names, position=q,
            reference=ref, out=out, term_names=law.term_names, nn_weights=law.weights(),
        )
        efforts[stamp] = out.effort
    return efforts, skipped


def _compare(bag: Path, output: Path, config: ControllerConfig, recorded: Recorded, *,
             efforts: dict[int, tuple[float, ...]], skipped: int) -> ReplayReport:
    n = len(config.joint_names)  # the law's joints, in its order (the recorded commands': the same law's)
    common = [s for s in efforts if s in recorded.commands and len(recorded.commands[s]) >= n]
    differences: list[JointDifference] = []
    identical = 0
    if common:
        ours = np.array([efforts[s] for s in common], dtype=np.float64)
        theirs = np.array([recorded.commands[s][:n] for s in common], dtype=np.float64)
        diff = ours - theirs
        differences = [
            JointDifference(float(np.max(np.abs(diff[:, j]))), float(np.sqrt(np.mean(diff[:, j] ** 2))))
            for j in range(n)
        ]
        identical = int(np.count_nonzero(np.all(ours.view(np.int64) == theirs.view(np.int64), axis=1)))
    return ReplayReport(
        bag=bag, output=output, controller=config.controller_type, trajectory=config.trajectory,
        replayed=len(efforts), skipped=skipped, compared=len(common), identical=identical,
        differences=differences, command_source=recorded.command_source, recorded_controller=recorded.controller,
    )
