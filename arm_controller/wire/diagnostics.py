"""``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``: what the plant reports (no rclpy).

The plant publishes a status when something happens (the watchdog trips or recovers,
a command is refused, the run aborts) and, in realtime mode, every
``diagnostics_period`` wall seconds; a lockstep run that goes well publishes nothing, so
its bag is exactly what it was. One status per array, named ``plant`` (``/arm/plant``
for a plant under the namespace ``/arm``: :func:`status_name`; /diagnostics is one
absolute topic that every arm on the domain shares), hardware id ``arm_sim``; its
key/values carry the counters (see :func:`plant_status`). The recorder keeps
/diagnostics in the bag (not a lockstep topic: it changes no lockstep count).

When the plant aborts a run, its ERROR status also carries ``run_status``
(``diverged``, ``timed_out`` or ``failed``) and ``sim_time_s`` (:func:`abort_values`); the recorder
reads them back (:func:`aborted`, from its own namespace's plant only) to close the bag
with that run status. A controller whose law fails publishes the same (status ``controller``,
``run_status`` ``failed``), so the bag of a run its law ended is ``failed``, not ``interrupted``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from arm_controller import wire
from arm_controller.result import DIVERGED, FAILED, TIMED_OUT
from arm_controller.wire.cdr import DiagnosticStatusTuple, decode_diagnostic_array, encode_diagnostic_array

__all__ = [
    "ABORT_STATUSES", "CONTROLLER", "DIVERGED", "ERROR", "FAILED", "HARDWARE_ID", "LEVEL_NAMES", "NAME", "OK",
    "RUN_STATUS", "SIM_TIME", "STALE", "TIMED_OUT", "WARN",
    "abort_values", "aborted", "encode", "plant_status", "read_bag", "status_name",
]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
NAME = "plant"
CONTROLLER = "controller"  # the controller's status: only when its law fails (run_status failed)
HARDWARE_ID = "arm_sim"


def status_name(namespace: str, node: str = NAME) -> str:
    """The name of ``node``'s status under the ROS ``namespace`` (``/`` or ``""``: ``plant``)."""
    namespace = namespace.rstrip("/")
    return f"{namespace}/{node}" if namespace else node


def plant_status(level: int, message: str, values: Mapping[str, Any], name: str = NAME) -> DiagnosticStatusTuple:
    """One DiagnosticStatus of the plant called ``name``; values are written with str() (floats with %g)."""
    def text(v: Any) -> str:
        return f"{v:g}" if isinstance(v, float) else str(v)

    return (level, name, message, HARDWARE_ID, tuple((k, text(v)) for k, v in values.items()))


RUN_STATUS = "run_status"
SIM_TIME = "sim_time_s"


ABORT_STATUSES = (DIVERGED, TIMED_OUT, FAILED)


def abort_values(values: Mapping[str, Any], status: str, sim_time_s: float) -> dict[str, Any]:
    """``values`` plus the run status of an aborted run (one of :data:`ABORT_STATUSES`) and
    the sim time it stopped at."""
    return {**values, RUN_STATUS: status, SIM_TIME: repr(round(float(sim_time_s), 9))}


def aborted(data: bytes, name: str | tuple[str, ...] = NAME) -> tuple[str, float, str] | None:
    """(run status, sim time, message) when the DiagnosticArray ``data`` says the run of the
    plant (or controller) called ``name`` (one of ``name``) aborted; another arm's nodes on the
    domain are not this run's."""
    names = (name,) if isinstance(name, str) else name
    for _level, status, message, _hw, values in decode_diagnostic_array(data)["status"]:
        if status not in names:
            continue
        found = dict(values)
        if found.get(RUN_STATUS) in ABORT_STATUSES:
            try:
                t = float(found.get(SIM_TIME, "nan"))
            except ValueError:
                t = float("nan")
            return found[RUN_STATUS], t, message
    return None


def encode(stamp_ns: int, *statuses: DiagnosticStatusTuple) -> bytes:
    """CDR bytes of a /diagnostics DiagnosticArray stamped ``stamp_ns`` holding ``statuses``."""
    return encode_diagnostic_array(stamp_ns, statuses)


def read_bag(path: str | Path) -> list[dict[str, Any]]:
    """Every /diagnostics status in a bag: ``{"stamp", "level", "name", "message", "values": {...}}``."""
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if c.topic == wire.DIAGNOSTICS]
        for _conn, _t, raw in reader.messages(connections=conns):
            msg = decode_diagnostic_array(bytes(raw))
            for level, name, message, _hw, values in msg["status"]:
                out.append({"stamp": msg["stamp"], "level": level, "name": name, "message": message,
                            "values": dict(values)})
    return out
