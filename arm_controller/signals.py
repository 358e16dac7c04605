"""Signals as exceptions: SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (no rclpy).

Used by the tools (through :func:`arm_controller.cli.common.guard`), the graph engine
(which stops its processes and closes the bag on the way out) and the nodes' spin loop.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = [
    "HANDLED_SIGNALS",
    "Interrupted",
    "exit_for_signal",
    "interrupted_cause",
    "signals_deferred",
    "signals_raise",
]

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


def interrupted_cause(exc: BaseException) -> Interrupted | None:
    """The signal's :class:`Interrupted` that ``exc`` came from, if any.

    The handler raises wherever the main thread is, and that can be inside a C extension's
    call back into Python: numba unpickles a compiled function's constants through one, and
    reports what it raised as ``SystemError: ... returned a result with an exception set``,
    the Interrupted as its cause (seen when SIGTERM met ``kernel.initial`` in arm-study).
    """
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, Interrupted):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def exit_for_signal(prog: str, exc: BaseException) -> int:
    """The signal behind ``exc`` (:func:`interrupted_cause`) as one line on stderr, and its exit
    status; ``exc`` raised again when no signal is behind it."""
    cause = interrupted_cause(exc)
    if cause is None:
        raise exc
    print(f"{prog}: {cause}", file=sys.stderr)
    return cause.exit_code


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


@contextmanager
def signals_deferred(signals: tuple[signal.Signals, ...] = HANDLED_SIGNALS) -> Iterator[None]:
    """Within the block, ``signals`` wait (blocked) and are delivered when it ends.

    For a step that must not be cut in two, such as creating a record in a shared store
    and keeping hold of it: the signal's handler (and its :class:`Interrupted`) runs right
    after the block, when the record is held. Main thread only; elsewhere a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # Blocking the signals in this thread is not enough: the kernel then hands a signal sent
    # to the process to another thread (a pool's, a heartbeat's), and Python runs the handler
    # here anyway, inside the block. So the handlers only note the signal meanwhile.
    arrived: list[int] = []
    handlers = {sig: signal.signal(sig, lambda signum, frame: arrived.append(signum)) for sig in signals}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)  # a blocked signal runs the noting handler here
        for sig, handler in handlers.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        for signum in dict.fromkeys(arrived):
            signal.raise_signal(signum)  # delivered now, to the handlers of the block's caller
