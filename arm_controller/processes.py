"""Start child processes in their own process group and always end them (no rclpy).

A :class:`ManagedProcess` starts a command in a new session (so it leads its
own process group, whose id equals its PID) and ends it by that id: SIGINT
(what Ctrl-C sends; rclpy nodes shut down cleanly on it), then SIGTERM, then
SIGKILL, each after a timeout. Signals go to the child's own process group, so
grandchildren it started end too; nothing outside that group is signalled.
Used as a context manager, the process is ended on exit whatever happened.

Typical use with a :class:`~arm_controller.isolation.DomainLease`::

    with DomainLease() as lease, ManagedProcess(cmd, env=lease.env()) as proc:
        ...
        code = proc.stop()
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Self

__all__ = ["ManagedProcess", "stop_process"]

_POLL_S = 0.01


def _group_alive(pgid: int) -> bool:
    """Whether any process is left in process group ``pgid``."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a member exists but is not ours; treat as alive
        return True
    return True


def _signal_group(pgid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        pass


def _wait_group_empty(pgid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while _group_alive(pgid):
        if time.monotonic() >= deadline:
            return False
        time.sleep(_POLL_S)
    return True


def stop_process(
    popen: subprocess.Popen[bytes],
    *,
    sigint_timeout: float = 5.0,
    sigterm_timeout: float = 3.0,
    kill_group: bool = True,
) -> int:
    """End ``popen`` by its PID: SIGINT, wait, SIGTERM, wait, SIGKILL; return its exit code.

    With ``kill_group`` (the child must have been started with
    ``start_new_session=True``), signals go to the group ``popen.pid`` leads,
    and members left after the leader has exited are ended too. An exit code
    below zero is ``-signal`` as in :attr:`subprocess.Popen.returncode`.
    """
    pid = popen.pid

    def send(sig: signal.Signals) -> None:
        if kill_group:
            _signal_group(pid, sig)
        elif popen.poll() is None:
            popen.send_signal(sig)

    if popen.poll() is None:
        for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout)):
            send(sig)
            try:
                popen.wait(timeout=timeout)
                break
            except subprocess.TimeoutExpired:
                continue
        else:
            send(signal.SIGKILL)
            popen.wait()
    code = popen.returncode
    assert code is not None
    if kill_group and _group_alive(pid):
        # The leader is gone (reaped) but members of its group remain. Linux
        # does not hand out a PID that is still some group's id, so these are
        # the child's own descendants.
        _signal_group(pid, signal.SIGTERM)
        if not _wait_group_empty(pid, sigterm_timeout):
            _signal_group(pid, signal.SIGKILL)
            _wait_group_empty(pid, 1.0)
    return code


class ManagedProcess:
    """A subprocess in its own process group that is always ended.

    ``stdout`` / ``stderr`` may be ``None`` (inherit), ``subprocess.PIPE``,
    ``subprocess.DEVNULL``, a file object or a path (opened for writing).
    """

    def __init__(
        self,
        cmd: Sequence[str | os.PathLike[str]],
        *,
        env: Mapping[str, str] | None = None,
        cwd: str | os.PathLike[str] | None = None,
        stdin: int | IO[bytes] | None = subprocess.DEVNULL,
        stdout: int | IO[bytes] | str | os.PathLike[str] | None = None,
        stderr: int | IO[bytes] | str | os.PathLike[str] | None = None,
        sigint_timeout: float = 5.0,
        sigterm_timeout: float = 3.0,
        start: bool = True,
    ) -> None:
        """Configure and (unless ``start=False``) start the process."""
        self.cmd = [os.fspath(part) for part in cmd]
        self.env = dict(env) if env is not None else None
        self.cwd = cwd
        self.sigint_timeout = sigint_timeout
        self.sigterm_timeout = sigterm_timeout
        self._stdin = stdin
        self._stdout = stdout
        self._stderr = stderr
        self._opened: list[IO[bytes]] = []
        self._popen: subprocess.Popen[bytes] | None = None
        self._returncode: int | None = None
        if start:
            self.start()

    def _stream(self, spec: int | IO[bytes] | str | os.PathLike[str] | None) -> int | IO[bytes] | None:
        if isinstance(spec, (str, os.PathLike)):
            handle = Path(spec).open("wb")  # noqa: SIM115 - closed in stop()
            self._opened.append(handle)
            return handle
        return spec

    def start(self) -> None:
        """Start the process (once)."""
        if self._popen is not None:
            raise RuntimeError("process already started")
        try:
            self._popen = subprocess.Popen(
                self.cmd,
                env=self.env,
                cwd=self.cwd,
                stdin=self._stdin,
                stdout=self._stream(self._stdout),
                stderr=self._stream(self._stderr),
                start_new_session=True,
            )
        except BaseException:
            self._close_files()
            raise

    @property
    def popen(self) -> subprocess.Popen[bytes]:
        """The underlying :class:`subprocess.Popen`."""
        if self._popen is None:
            raise RuntimeError("process not started")
        return self._popen

    @property
    def pid(self) -> int:
        """PID of the child, which is also its process group id."""
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code once ended (negative: killed by that signal), else ``None``."""
        if self._popen is None:
            return None
        return self._popen.poll()

    def running(self) -> bool:
        """Whether the child has not yet exited."""
        return self._popen is not None and self._popen.poll() is None

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the child to exit by itself; raises ``subprocess.TimeoutExpired``."""
        return self.popen.wait(timeout=timeout)

    def stop(self, sigint_timeout: float | None = None, sigterm_timeout: float | None = None) -> int:
        """End the child (SIGINT, SIGTERM, SIGKILL, with timeouts) and return its exit code."""
        if self._popen is None:
            raise RuntimeError("process not started")
        if self._returncode is None:
            self._returncode = stop_process(
                self._popen,
                sigint_timeout=self.sigint_timeout if sigint_timeout is None else sigint_timeout,
                sigterm_timeout=self.sigterm_timeout if sigterm_timeout is None else sigterm_timeout,
            )
            for pipe in (self._popen.stdin, self._popen.stdout, self._popen.stderr):
                if pipe is not None:
                    pipe.close()
            self._close_files()
        return self._returncode

    def _close_files(self) -> None:
        for handle in self._opened:
            handle.close()
        self._opened.clear()

    def __enter__(self) -> Self:
        if self._popen is None:
            self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._popen is not None:
            self.stop()

    def __repr__(self) -> str:
        state = "not started" if self._popen is None else f"pid={self._popen.pid}, returncode={self.returncode}"
        return f"ManagedProcess({self.cmd!r}, {state})"
