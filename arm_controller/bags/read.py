"""Reading a recorded run back from its rosbag2/MCAP bag (rosbags ``AnyReader``).

``read_run(path)`` returns the same :class:`~arm_controller.result.RunResult` as the
in-process engine, from ``/controller_state`` (what the controller saw and did) and
``/joint_states`` (true velocity, applied torque). The law's internal terms come back
as signals named by the message's ``term_names`` (layout 2; bags of layout 1, with one
field per paper term, are refused as undecodable). A missing, empty, truncated or
foreign bag raises :class:`BagError` with one line naming the file and what is wrong;
so does a chunk whose CRC does not match (rosbags checks every non-zero chunk CRC, and
every bag written here carries them: :class:`arm_controller.bags.write.CrcWriter`).
``read_run`` does not judge the run's status: :func:`arm_controller.bags.runinfo.load_run` does.

A run recorded under a ROS namespace has its topics under it (``/arm/joint_states``;
``/clock`` and ``/diagnostics`` stay absolute): :func:`run_topic_names` maps the recorded
names to the run's topics, so every reader takes such a bag as it takes one without a
namespace. A bag holds one run: topics of the run under two namespaces are refused.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from arm_controller import wire
from arm_controller.errors import ArmControllerError
from arm_controller.result import RunResult
from arm_controller.wire.cdr import (
    CONTROLLER_STATE,
    JOINT_STATE,
    CdrError,
    ControllerStateCodec,
    FixedLayout,
    JointStateCodec,
    Schema,
    decode,
    decode_columns,
)
from arm_sim import safe_yaml

# RunResult signals taken from ControllerState fields of the same name (the terms follow).
_FROM_STATE = (
    "position", "velocity", "reference_position", "reference_velocity", "reference_acceleration", "effort",
)


class BagError(ArmControllerError, RuntimeError):
    """A bag cannot be scored; the message names the file and what is missing."""


def read_metadata(bag: Path, lenient: bool = False) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` of ``bag/metadata.yaml``; None when there is none.

    Read with :func:`arm_sim.safe_yaml.load` before anything else parses the file (rosbags
    would too): aliases ("billion laughs") and duplicate keys are refused with a BagError
    naming the file. A file that cannot be read or is not rosbag2 metadata raises BagError
    too, or gives None when ``lenient``; a refused one raises in both cases."""
    meta = Path(bag) / "metadata.yaml"
    try:
        text = meta.read_text()
        info = safe_yaml.load(text)["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("rosbag2_bagfile_information is not a mapping")
    except FileNotFoundError:
        return None
    except safe_yaml.RefusedYamlError as exc:
        raise BagError(f"{meta}: refused: {exc}") from None
    except OSError as exc:
        if lenient:
            return None
        raise BagError(f"{meta}: cannot be read ({exc.strerror})") from None
    except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError) as exc:
        if lenient:
            return None
        reason = "no rosbag2_bagfile_information" if isinstance(exc, KeyError) else exc.__class__.__name__
        raise BagError(f"{meta}: not rosbag2 metadata ({reason})") from None
    return info


def check_yaml(path: Path) -> None:
    """BagError when YAML of the bag at ``path`` (a directory or an ``.mcap``) is refused by
    :func:`arm_sim.safe_yaml.load`: its ``metadata.yaml`` and the ``offered_qos_profiles`` of
    each MCAP channel in the files' summaries. Called before rosbags parses them (with its
    own YAML loader, which takes aliases)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    if path.is_dir():
        read_metadata(path, lenient=True)
    for mcap in sorted(path.glob("*.mcap")) if path.is_dir() else [path]:
        try:
            with mcap.open("rb") as stream:
                summary = make_reader(stream).get_summary()
        except (McapError, OSError, EOFError, ValueError, StopIteration):
            continue  # not readable this way: the reader says what is wrong
        for channel in summary.channels.values() if summary is not None else ():
            text = channel.metadata.get("offered_qos_profiles", "")
            try:
                safe_yaml.load(text)
            except safe_yaml.RefusedYamlError as exc:
                raise BagError(f"{mcap}: channel {channel.topic}: offered_qos_profiles refused: {exc}") from None
            except yaml.YAMLError:
                pass  # not ours to judge: rosbags reports it


def run_topic_names(names: Iterable[str], where: Path | str) -> dict[str, str]:
    """Recorded name -> run topic (``/arm/joint_states`` -> ``/joint_states``) for the run's topics in ``names``.

    Other names are left out. BagError (naming ``where``) when the run's topics are under
    more than one namespace: a bag of one run has one."""
    mapping: dict[str, str] = {}
    spaces: set[str] = set()
    for name in names:
        split = wire.split_namespace(name)
        if split is None:
            continue
        namespace, topic = split
        if topic not in wire.GLOBAL_TOPICS:
            spaces.add(namespace)
        mapping[name] = topic
    if len(spaces) > 1:
        listed = ", ".join(sorted(ns or "/" for ns in spaces))
        raise BagError(f"{where}: the run's topics are under {len(spaces)} namespaces ({listed}); "
                       "a bag of one run has one")
    return mapping


def read_raw(path: Path, topics: tuple[str, ...]) -> dict[str, list[bytes]]:
    """The CDR bytes of every message per run topic (under the bag's namespace), in log-time order."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    out: dict[str, list[bytes]] = {t: [] for t in topics}
    check_yaml(path)  # refused before rosbags parses it
    try:
        with AnyReader([path]) as reader:
            names = run_topic_names((c.topic for c in reader.connections), path)
            conns = [c for c in reader.connections if names.get(c.topic) in topics]
            if not conns:  # rosbags reads every connection when given none
                return out
            for conn, _stamp, raw in reader.messages(connections=conns):
                out[names[conn.topic]].append(bytes(raw))
    except ReaderError as exc:  # e.g. "Chunk checksum mismatch." (rosbags checks the chunk CRCs)
        raise BagError(f"{path}: corrupt bag ({str(exc).rstrip('.')})") from None
    except (AnyReaderError, OSError) as exc:  # OSError: e.g. a directory without metadata.yaml
        raise BagError(f"{path}: not a readable rosbag2 bag ({exc})") from None
    except (EOFError, ValueError, KeyError, IndexError, AssertionError) as exc:  # truncated / corrupt data
        raise BagError(f"{path}: truncated or corrupt bag ({exc.__class__.__name__}: {exc})") from None
    return out


def columns(schema: Schema, layout: FixedLayout, raws: list[bytes], joints: int = 2) -> dict[str, Any]:
    """Numpy columns of messages: vectorised when all share ``layout``, else one by one (arrays padded
    or cut to ``joints`` values)."""
    fast = decode_columns(layout, raws)
    if fast is not None:
        return fast
    rows = [decode(schema, r) for r in raws]
    out: dict[str, Any] = {}
    for name, kind in schema:
        if kind in ("string", "string[]"):
            continue
        if name == "terms":  # all of them, as many as the first message has
            width = len(rows[0][name])
            out[name] = np.array([(*r[name], *[np.nan] * width)[:width] for r in rows], dtype=float)
        elif kind.endswith("[]"):
            out[name] = np.array([(*r[name], *[np.nan] * joints)[:joints] for r in rows], dtype=float)
        else:
            out[name] = np.array([r[name] for r in rows])
    return out


def read_run(path: str | Path) -> RunResult:
    """The run recorded in the bag at ``path``, as arrays (what the in-process engine returns)."""
    path = Path(path)
    raw = read_raw(path, (wire.CONTROLLER_STATE, wire.JOINT_STATES))
    states = raw[wire.CONTROLLER_STATE]
    if not states:
        raise BagError(f"{path}: no {wire.CONTROLLER_STATE} messages (not a run recorded by arm_controller?)")
    try:
        first = decode(CONTROLLER_STATE, states[0])
        names = first["joint_names"]
        term_names = first["term_names"]
        if len(first["terms"]) != len(term_names) * len(names):
            raise CdrError(f"{len(first['terms'])} term values for {len(term_names)} terms x {len(names)} joints")
        codec = ControllerStateCodec(first["controller_type"], names, term_names)
        layout = codec.layout(len(first["nn_weights"]))
        n = len(names)
        st = columns(CONTROLLER_STATE, layout, states, n)
        joints = raw[wire.JOINT_STATES]
        js = columns(JOINT_STATE, JointStateCodec(names).layout(n, n, n), joints, n) if joints else None
    except CdrError as exc:
        raise BagError(f"{path}: undecodable message ({exc}; bags of ControllerState layout 1, recorded "
                       "before controller plugins, are not readable)") from None
    stamps = np.asarray(st["stamp"], dtype=np.int64)
    signals = {name: np.asarray(st[name], dtype=float).reshape(-1, n) for name in _FROM_STATE}
    if term_names:
        terms = np.asarray(st["terms"], dtype=float).reshape(len(stamps), -1)
        for i, name in enumerate(term_names):
            signals[name] = terms[:, n * i:n * i + n]
    nan = np.full((len(stamps), n), np.nan)
    signals["true_velocity"], signals["applied_effort"] = nan, nan.copy()
    if js is not None:
        jstamps = np.asarray(js["stamp"], dtype=np.int64)
        order = np.argsort(jstamps, kind="stable")
        where = np.clip(np.searchsorted(jstamps[order], stamps), 0, len(jstamps) - 1)
        match = jstamps[order][where] == stamps
        picked = order[where]
        for signal, field in (("true_velocity", "velocity"), ("applied_effort", "effort")):
            values = np.asarray(js[field], dtype=float).reshape(-1, n)[picked]
            signals[signal] = np.where(match[:, None], values, np.nan)
    dt = float(np.median(np.diff(stamps))) * 1e-9 if len(stamps) > 1 else 0.0
    return RunResult(
        controller=str(first["controller_type"]),
        trajectory="",
        seed=-1,
        dt=dt,
        time=(stamps * 1e-9).astype(np.float64),
        signals=signals,
        nn_weight_norm=np.asarray(st["nn_weight_norm"], dtype=float),
        engine="graph",
        records_weights=len(first["nn_weights"]) > 0,
    )
