"""Reading a recorded run back from its rosbag2/MCAP bag (rosbags ``AnyReader``).

``read_run(path)`` returns the same :class:`~arm_controller.engine.RunResult` as the
in-process engine, from ``/controller_state`` (what the controller saw and did) and
``/joint_states`` (true velocity, applied torque). A missing, empty, truncated or
foreign bag raises :class:`BagError` with one line naming the file and what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError

from arm_controller.engine import SIGNALS, RunResult

STATE_TOPIC = "/controller_state"
JOINT_TOPIC = "/joint_states"
COMMAND_TOPIC = "/robot_joint_commands"

# RunResult signal -> ControllerState field
_FROM_STATE = {
    "position": "position", "velocity": "velocity", "reference_position": "reference_position",
    "reference_velocity": "reference_velocity", "reference_acceleration": "reference_acceleration",
    "effort": "effort", "sliding_surface": "sliding_surface", "u_eq": "u_eq", "u_nn": "u_nn",
    "u_tde": "u_tde", "u_r": "u_r", "tde_estimate": "tde_estimate", "nn_output": "nn_output",
}


class BagError(RuntimeError):
    """A bag cannot be scored; the message names the file and what is missing."""


def _pair(values: Any) -> tuple[float, float]:
    v = list(values)
    return (float(v[0]), float(v[1])) if len(v) >= 2 else (0.0, 0.0)


def read_messages(path: Path, topics: tuple[str, ...]) -> dict[str, list[tuple[int, Any]]]:
    """Deserialized messages per topic as (log time ns, message)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in topics}
    try:
        with AnyReader([path]) as reader:
            conns = [c for c in reader.connections if c.topic in topics]
            for conn, stamp, raw in reader.messages(connections=conns):
                out[conn.topic].append((stamp, reader.deserialize(raw, conn.msgtype)))
    except (AnyReaderError, OSError) as exc:  # OSError: e.g. a directory without metadata.yaml
        raise BagError(f"{path}: not a readable rosbag2 bag ({exc})") from None
    except (EOFError, ValueError, KeyError, IndexError, AssertionError) as exc:  # truncated / corrupt data
        raise BagError(f"{path}: truncated or corrupt bag ({exc.__class__.__name__}: {exc})") from None
    return out


def read_run(path: str | Path) -> RunResult:
    """The run recorded in the bag at ``path``, as arrays."""
    path = Path(path)
    msgs = read_messages(path, (STATE_TOPIC, JOINT_TOPIC))
    states = msgs[STATE_TOPIC]
    if not states:
        raise BagError(f"{path}: no {STATE_TOPIC} messages (not a run recorded by arm_controller?)")
    joints = {stamp: m for stamp, m in msgs[JOINT_TOPIC]}
    first = states[0][1]
    signals: dict[str, list[tuple[float, float]]] = {name: [] for name in SIGNALS}
    stamps = []
    norms = []
    for stamp, m in states:
        stamps.append(stamp)
        for name, attr in _FROM_STATE.items():
            signals[name].append(_pair(getattr(m, attr)))
        j = joints.get(stamp)
        signals["true_velocity"].append(_pair(j.velocity) if j is not None else (float("nan"),) * 2)
        signals["applied_effort"].append(_pair(j.effort) if j is not None else (float("nan"),) * 2)
        norms.append(float(m.nn_weight_norm))
    t = np.array(stamps, dtype=np.int64)
    dt = float(np.median(np.diff(t))) * 1e-9 if len(t) > 1 else 0.0
    return RunResult(
        controller=str(first.controller_type),
        trajectory="",
        seed=-1,
        dt=dt,
        time=t * 1e-9,
        signals={k: np.array(v, dtype=float).reshape(-1, 2) for k, v in signals.items()},
        nn_weight_norm=np.array(norms),
        engine="graph",
    )
