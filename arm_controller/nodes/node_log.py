"""Log lines from the hot path without rclpy's per-call caller lookup.

rclpy's ``RcutilsLogger.log`` finds its caller with ``inspect.getframeinfo`` (which reads
the source file's lines) and ``os.path.realpath`` on every frame up the stack, for every
line: about 0.3 ms a line here, against 5 us for the rcutils call that prints it
(``python bench/log_line.py``). A realtime plant logs its progress inside a 1 kHz tick,
so its once-a-second line cost a third of a sample period. :class:`QuickLog` makes the
same call into rcutils (the same console format, ``/rosout`` and log file) with the
caller's function, file (absolute, as rclpy gives it) and line taken from the frame
directly. It has no filters (``once``, ``throttle_duration_sec``): use the node's logger
for those.
"""

from __future__ import annotations

import os
import sys

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.impl.logging_severity import LoggingSeverity
from rclpy.impl.rcutils_logger import RcutilsLogger

__all__ = ["QuickLog"]


class QuickLog:
    """``info``, ``warning`` and ``error`` of ``logger`` (a node's ``get_logger()``), each line cheap."""

    def __init__(self, logger: RcutilsLogger) -> None:
        self.name = logger.name
        self._logger = logger

    def _log(self, severity: LoggingSeverity, message: str) -> None:
        if not self._logger.is_enabled_for(severity):
            return
        caller = sys._getframe(2)  # the caller of info/warning/error
        _rclpy.rclpy_logging_rcutils_log(severity, self.name, message, caller.f_code.co_name,
                                         os.path.abspath(caller.f_code.co_filename),  # noqa: PTH100  # no realpath: no syscall
                                         caller.f_lineno)

    def info(self, message: str) -> None:
        """One INFO line."""
        self._log(LoggingSeverity.INFO, message)

    def warning(self, message: str) -> None:
        """One WARN line."""
        self._log(LoggingSeverity.WARN, message)

    def error(self, message: str) -> None:
        """One ERROR line."""
        self._log(LoggingSeverity.ERROR, message)
