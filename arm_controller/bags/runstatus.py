"""How a recorded run ended, stored in the bag (no rclpy).

The recorder (and :class:`arm_controller.bags.write.RunBagWriter`) writes a
:class:`RunStatus` into the rosbag2 bag's ``custom_data``, keys prefixed
``arm_controller.``. rosbags writes ``custom_data`` into ``metadata.yaml`` and into the
MCAP file's ``rosbag2`` metadata record (``serialized_metadata``), so rosbags alone
(``Reader(bag).metadata["custom_data"]``) and mcap alone (``iter_metadata()``) read it.

Statuses: ``complete`` (every planned step recorded), ``interrupted`` (closed before
that: SIGINT/SIGTERM/SIGHUP, or a bag rebuilt by arm-bag-recover), ``diverged`` and
``timed_out`` (the plant aborted the run, at ``time_s``), ``failed`` (e.g. a write
error). ``unknown`` is never written: it is what a bag without a status reads as
when its content does not prove it complete. ``law_distribution``, ``law_version`` and
``law_label`` say which law produced the run (the distribution that registered the
controller type when it ran, and its label): tables of the bag use them, whatever is
installed later (bags recorded before them hold ``""``).
"""

from __future__ import annotations

import math
from pathlib import Path

from arm_controller.bags.read import read_metadata
from arm_controller.result import STATUSES, RunStatus

PREFIX = "arm_controller."
_FIELDS = ("status", "time_s", "planned_steps", "recorded_steps", "detail", "controller", "trajectory", "seed",
           "duration_s", "law_distribution", "law_version", "law_label")


def _text(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).split())  # one line


def to_custom_data(status: RunStatus) -> dict[str, str]:
    """``custom_data`` entries (str -> str) for ``status``."""
    if status.status not in STATUSES:
        raise ValueError(f"run status {status.status!r}; expected one of {', '.join(STATUSES)}")
    return {PREFIX + name: _text(getattr(status, name)) for name in _FIELDS}


def from_custom_data(data: dict[str, str] | None) -> RunStatus | None:
    """The status in ``custom_data`` (None when it holds none, or a malformed one)."""
    if not data or PREFIX + "status" not in data:
        return None
    get = {name: str(data.get(PREFIX + name, "")) for name in _FIELDS}
    try:
        time_s = float(get["time_s"]) if get["time_s"] else math.nan
        duration = float(get["duration_s"]) if get["duration_s"] else None
        return RunStatus(
            status=get["status"], time_s=time_s, planned_steps=int(get["planned_steps"] or 0),
            recorded_steps=int(get["recorded_steps"] or 0), detail=get["detail"], controller=get["controller"],
            trajectory=get["trajectory"], seed=int(get["seed"] or -1), duration_s=duration,
            law_distribution=get["law_distribution"], law_version=get["law_version"], law_label=get["law_label"],
        )
    except ValueError:
        return None


def read_status(bag: Path) -> RunStatus | None:
    """The status recorded in ``bag`` (a bag directory), None for a bag written without one
    (before run statuses existed, or not closed: no ``metadata.yaml``, or an unreadable one).
    BagError for a ``metadata.yaml`` refused by :func:`~arm_controller.bags.read.read_metadata`."""
    info = read_metadata(Path(bag), lenient=True)
    custom = info.get("custom_data") if info is not None else None
    return from_custom_data(custom if isinstance(custom, dict) else None)
