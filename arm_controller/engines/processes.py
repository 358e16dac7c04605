"""Start child processes in their own process group and always end them (no rclpy).

A :class:`ManagedProcess` starts a command in a new session (so it leads its
own process group, whose id equals its PID) and ends it by that id: SIGINT
(what Ctrl-C sends; rclpy nodes shut down cleanly on it), then SIGTERM, then
SIGKILL, each after a timeout. Signals go to the child's own process group, so
grandchildren it started end too; nothing outside that group is signalled.
Used as a context manager, the process is ended on exit whatever happened.

A child also dies with its parent, whatever ends the parent (a signal, SIGKILL, a
crash): it is started with the parent-death signal SIGTERM (Linux
``prctl(PR_SET_PDEATHSIG)``, set between fork and exec, kept across the venv's
re-exec; a parent that died before it was set is caught by comparing ``getppid()``),
and learns its parent's PID from ``ARM_CONTROLLER_PARENT_PID`` so that the nodes'
spin loop watches it too (arm_controller.nodes.runtime). The kernel sends that signal
when the *thread* that started the child ends, so it is only set for children started
from the main thread; others rely on the nodes' watch. :func:`stop_all` signals
several children's groups at once and waits for all of them together.

Typical use with a :class:`~arm_controller.engines.isolation.DomainLease`::

    with DomainLease() as lease, ManagedProcess(cmd, env=lease.env()) as proc:
        ...
        code = proc.stop()
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Self

__all__ = ["PARENT_PID_ENV", "ManagedProcess", "stop_all", "stop_process"]

_POLL_S = 0.01
PARENT_PID_ENV = "ARM_CONTROLLER_PARENT_PID"
"""Set in every child's environment to the PID of the process that started it."""
_PR_SET_PDEATHSIG = 1


def _load_prctl() -> Callable[..., int] | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl  # type: ignore[no-any-return]
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()  # resolved before any fork: the child only calls it


def _die_with(parent: int) -> Callable[[], None]:
    """A preexec_fn: SIGTERM to the child when ``parent`` ends, or exit now if it already has."""
    prctl = _PRCTL

    def preexec() -> None:
        if prctl is not None:
            prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the signal was armed
            os._exit(128 + int(signal.SIGTERM))

    return preexec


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
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, sig)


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


def stop_all(
    procs: Iterable[ManagedProcess], sig: signal.Signals = signal.SIGTERM, timeout: float = 1.5,
    kill_timeout: float = 0.5,
) -> dict[ManagedProcess, float]:
    """Signal every process group of ``procs`` at once, wait for all, SIGKILL what is left.

    Returns, per process, the seconds from the signal until its group was empty (what a
    caller reports as the stop time); all are ended and reaped on return.
    """
    started = [p for p in procs if p.started]
    t0 = time.monotonic()
    for proc in started:
        if proc.running() or _group_alive(proc.pid):
            _signal_group(proc.pid, sig)
    gone: dict[ManagedProcess, float] = {}
    deadline = t0 + timeout
    for escalate in (False, True):
        while True:
            for proc in started:
                if proc not in gone and proc.popen.poll() is not None and not _group_alive(proc.pid):
                    gone[proc] = time.monotonic() - t0
            if len(gone) == len(started) or time.monotonic() >= deadline:
                break
            time.sleep(_POLL_S)
        if len(gone) == len(started) or escalate:
            break
        for proc in started:
            if proc not in gone:
                _signal_group(proc.pid, signal.SIGKILL)
        deadline = time.monotonic() + kill_timeout
    for proc in started:
        proc.stop(0.0, 0.0)  # reap, close pipes and files (all ended by now, or killed here)
    return gone


class ManagedProcess:
    """A subprocess in its own process group that is always ended and dies with its parent.

    ``stdout`` / ``stderr`` may be ``None`` (inherit), ``subprocess.PIPE``,
    ``subprocess.DEVNULL``, a file object or a path (opened for writing, or created
    exclusively with ``exclusive=True``). ``pass_fds`` are inherited (e.g. a lease's
    lock socket). ``die_with_parent`` (default) arms the parent-death signal.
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
        pass_fds: Sequence[int] = (),
        die_with_parent: bool = True,
        exclusive: bool = False,
        name: str | None = None,
    ) -> None:
        """Configure and (unless ``start=False``) start the process."""
        self.cmd = [os.fspath(part) for part in cmd]
        self.env = dict(env) if env is not None else None
        self.pass_fds = tuple(pass_fds)
        self.die_with_parent = die_with_parent
        self.exclusive = exclusive
        self.name = name or (self.cmd[2] if len(self.cmd) > 2 and self.cmd[1] == "-m" else Path(self.cmd[0]).name)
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
            path = Path(spec)
            for opened in self._opened:  # stdout and stderr to one file: one handle, one offset
                if Path(opened.name) == path:
                    return opened
            handle = path.open("xb" if self.exclusive else "wb")  # closed in stop()
            self._opened.append(handle)
            return handle
        return spec

    def start(self) -> None:
        """Start the process (once)."""
        if self._popen is not None:
            raise RuntimeError("process already started")
        env = dict(os.environ if self.env is None else self.env)
        env[PARENT_PID_ENV] = str(os.getpid())
        # The kernel fires PDEATHSIG when the forking *thread* ends: main thread only.
        arm = self.die_with_parent and threading.current_thread() is threading.main_thread()
        try:
            self._popen = subprocess.Popen(
                self.cmd,
                env=env,
                cwd=self.cwd,
                stdin=self._stdin,
                stdout=self._stream(self._stdout),
                stderr=self._stream(self._stderr),
                start_new_session=True,
                pass_fds=self.pass_fds,
                preexec_fn=_die_with(os.getpid()) if arm else None,  # noqa: PLW1509 - async-signal-safe calls only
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
    def started(self) -> bool:
        """Whether :meth:`start` has run."""
        return self._popen is not None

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
