"""Signals as exceptions: SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (no rclpy).

Used by the tools (through :func:`arm_controller.cli.common.guard`), the graph engine
(which stops its processes and closes the bag on the way out) and the nodes' spin loop.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["HANDLED_SIGNALS", "Interrupted", "signals_raise"]

HANDLED_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(BaseException):
    """A signal asked the tool to stop; ``exit_code`` is ``128 + signum``.

    A BaseException, like KeyboardInterrupt, so ``except Exception`` does not swallow it.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(f"interrupted by {self.name}")

    @property
    def exit_code(self) -> int:
        """The tool's exit status, ``128 + signum`` (the shell's convention)."""
        return 128 + self.signum


@contextmanager
def signals_raise(signals: tuple[signal.Signals, ...] = HANDLED_SIGNALS) -> Iterator[None]:
    """Within the block, each of ``signals`` raises :class:`Interrupted` (main thread only).

    A second signal while the first is being handled is ignored, so clean-up is not
    itself interrupted; the previous handlers come back on exit.
    """
    state = {"raised": False}

    def handler(signum: int, _frame: FrameType | None) -> None:
        if state["raised"]:
            return
        state["raised"] = True
        raise Interrupted(signum)

    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
