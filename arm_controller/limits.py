"""The open-file limit a tool or node needs, checked (and raised, when allowed) at start.

ROS 2 opens dozens of shared libraries, sockets and epoll instances in every process.
With too few file descriptors a process fails with a message that hides the cause:
``PackageNotFoundError: No package metadata was found for rosbags`` (importlib.metadata
skips the directory it could not open), a ``dlopen`` error, ``epoll: Too many open
files`` or a Rust panic of the live view. Measured (``ulimit -n N; arm-experiment
--engine graph|composed``): one run needs 24, 28 with ``--live``; at 20 it fails.

:func:`ensure_open_files` raises the soft limit to :data:`WANTED_OPEN_FILES` (or the
hard limit, if lower) when it is below :data:`MIN_OPEN_FILES`, as a process may; when
the hard limit is below that too, it raises an ``OSError(EMFILE)`` whose message says so.
The tools (:func:`arm_controller.cli.common.guard`) and the nodes
(:func:`arm_controller.nodes.runtime.init_rclpy`) call it first; their children inherit
the raised limit.
"""

from __future__ import annotations

import errno
import resource

__all__ = ["MIN_OPEN_FILES", "WANTED_OPEN_FILES", "ensure_open_files", "open_file_limit"]

MIN_OPEN_FILES = 64  # twice the 28 a run with --live was measured to need
WANTED_OPEN_FILES = 1024


def open_file_limit() -> int:
    """The soft limit on open files of this process (``ulimit -n``); -1 when unlimited."""
    soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    return -1 if soft == resource.RLIM_INFINITY else int(soft)


def ensure_open_files(minimum: int = MIN_OPEN_FILES) -> None:
    """At least ``minimum`` open files for this process (and the processes it starts).

    OSError(EMFILE) naming the limit when the hard limit does not allow it."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY or soft >= minimum:
        return
    target = WANTED_OPEN_FILES if hard == resource.RLIM_INFINITY else min(hard, WANTED_OPEN_FILES)
    if target >= minimum:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            return
        except (OSError, ValueError):
            pass
    raise OSError(errno.EMFILE, f"the open-file limit is {soft} (ulimit -n, hard limit {hard}); ROS 2 needs at "
                                f"least {minimum} per process: raise it (e.g. ulimit -n {WANTED_OPEN_FILES})")
