"""The project's base error type, and the one-line description of an OSError.

:class:`ArmControllerError` is defined in :mod:`arm_sim.errors` (the simulator raises
it too) and re-exported here; every concern's own error type derives from it.
"""

from __future__ import annotations

import errno
import os
import resource
from pathlib import Path

from arm_sim.errors import ArmControllerError

__all__ = ["ArmControllerError", "describe_os_error"]


def describe_os_error(exc: OSError) -> str:
    """``<path>: <reason>`` for an OSError, naming the disk on ENOSPC and the limit on EMFILE."""
    where = exc.filename if exc.filename is not None else ""
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC and where:
        return f"{where}: no space left on the disk holding {_mount_point(os.fspath(where))}"
    if exc.errno == errno.EMFILE and reason == os.strerror(errno.EMFILE):  # not one of limits' own messages
        limit = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        reason = f"too many open files (this process may open {limit}: ulimit -n; raise it)"
    return f"{where}: {reason}" if where else reason


def _mount_point(path: str) -> str:
    where = Path(path).absolute()
    while not where.exists():
        where = where.parent
    while not where.is_mount():
        where = where.parent
    return str(where)
