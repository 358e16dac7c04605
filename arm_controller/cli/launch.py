"""The tools' console entry point: signals handled from the first line, imports included.

``setup.py`` points every tool (``arm-experiment``, ``arm-tune``, ...) at :func:`main`, which
finds the tool by the name it was run as. A tool module imports numpy, numba and the
controllers before its ``main()`` (and :func:`arm_controller.cli.common.guard`) can run:
half a second on a quiet machine, several under load. Without this module a Ctrl-C then
ended the tool with Python's KeyboardInterrupt traceback and a death by SIGINT, not with
one line and 130 (docs/integrity.md).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

from arm_controller.cli.reference import TOOLS
from arm_controller.signals import Interrupted, exit_for_signal, signals_raise

__all__ = ["launch", "main"]


def launch(tool: str, module: str, argv: Sequence[str] | None = None) -> int:
    """Import ``module`` and run its ``main(argv)`` with SIGINT, SIGTERM and SIGHUP already raising
    :class:`Interrupted`; a signal before the tool's own handling ends it with one line."""
    try:
        with signals_raise():
            code: int = importlib.import_module(module).main(argv)
            return code
    except (Interrupted, SystemError) as exc:  # SystemError: an Interrupted a C extension wrapped
        return exit_for_signal(tool, exc)


def main() -> int:
    """The entry point of every tool: the tool is the name this process was run as."""
    tool = Path(sys.argv[0]).name
    modules = dict(TOOLS)
    if tool not in modules:
        print(f"arm_controller: no tool named {tool!r}; the tools are {', '.join(modules)}", file=sys.stderr)
        return 2
    return launch(tool, modules[tool])
