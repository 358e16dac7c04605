"""Real-time scheduling of a node's executor thread: SCHED_FIFO priority and CPU pinning (no rclpy).

A node that serves an arm at 1 kHz on a general-purpose kernel misses samples when the
kernel hands its CPU to another process; ros2_control's controller_manager runs its update
loop with ``SCHED_FIFO`` at ``thread_priority`` (50) and optionally pinned by
``cpu_affinity`` for this reason. The plant and controller nodes take the same two
parameters (docs/hardware.md, "Real-time limits"):

* ``thread_priority`` 0 (the default) keeps the normal time-sharing scheduler; 1-99 puts the
  thread that spins the executor (it runs every callback) under ``SCHED_FIFO`` at that
  priority. The middleware's own threads keep theirs.
* ``cpu_affinity`` -1 (the default) leaves the thread free; a CPU index pins it there.

Asking for what the process may not have (no ``CAP_SYS_NICE`` and ``ulimit -r`` below the
priority, a CPU it cannot use) is a :class:`~arm_sim.params.ConfigError` naming the
parameter and what would allow it: a node asked to run real-time never runs silently
without it. The kernel's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``,
95 % by default) keeps a runaway FIFO thread from locking the machine.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from arm_sim.params import ConfigError, param

__all__ = ["SCHEDULING_FIELDS", "SchedulingConfig", "apply", "describe"]

MAX_PRIORITY = 99  # SCHED_FIFO's range on Linux is 1-99


@dataclass(frozen=True)
class SchedulingConfig:
    """How the node's executor thread is scheduled (the names of ros2_control's controller_manager)."""

    thread_priority: int = field(
        default=0,
        metadata=param("SCHED_FIFO priority of the thread that runs the callbacks (1-99; 0: the normal "
                       "time-sharing scheduler). Needs CAP_SYS_NICE or an rtprio limit (ulimit -r) at least "
                       "this high", minimum=0, maximum=MAX_PRIORITY),
    )
    cpu_affinity: int = field(
        default=-1, metadata=param("Pin that thread to this CPU (-1: any CPU)", minimum=-1)
    )


SCHEDULING_FIELDS = frozenset({"thread_priority", "cpu_affinity"})  # fixed once the node runs


def apply(config: SchedulingConfig) -> None:
    """Schedule the calling thread as ``config`` asks (threads it starts later inherit it).

    ConfigError when the process may not: the parameter, the value and what allows it.
    """
    if config.cpu_affinity >= 0:
        usable = sorted(os.sched_getaffinity(0))
        if config.cpu_affinity not in usable:
            raise ConfigError("cpu_affinity", f"got {config.cpu_affinity}; this process may run on the CPUs "
                                              f"{usable} only (-1: any CPU)")
        for tid in _threads():
            os.sched_setaffinity(tid, {config.cpu_affinity})
    if config.thread_priority > 0:
        try:
            for tid in _threads():
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(config.thread_priority))
        except PermissionError:
            soft, _ = _rtprio_limit()
            raise ConfigError("thread_priority",
                              f"got {config.thread_priority}; this process may not use SCHED_FIFO (no CAP_SYS_NICE, "
                              f"and its rtprio limit is {soft}: raise it with ulimit -r or "
                              "/etc/security/limits.conf), or set thread_priority 0 to run without") from None


def describe() -> str:
    """The calling thread's policy, priority and CPUs, for the node's start-up line."""
    policy = os.sched_getscheduler(0)
    name = {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(policy, "SCHED_OTHER")
    priority = os.sched_getparam(0).sched_priority
    cpus = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
    return f"{name} {priority}, CPUs {cpus}" if priority else f"{name}, CPUs {cpus}"


def _threads() -> list[int]:
    """The process's threads: the executor's and the middleware's (DDS receive threads wake the executor)."""
    try:
        return [int(t.name) for t in Path("/proc/self/task").iterdir()]
    except OSError:
        return [0]


def _rtprio_limit() -> tuple[int, int]:
    import resource

    return resource.getrlimit(resource.RLIMIT_RTPRIO)
