"""One Foxglove live view for a whole invocation: a live session process joined to each run in turn (no rclpy).

``arm-experiment --live`` starts a :class:`LiveView` before the first run: one process
(:mod:`arm_controller.nodes.live_session`) that binds the WebSocket port at once (a port
in use is one line and exit 2 before any graph starts) and keeps the server for every
run, so a Foxglove client connects once. Each graph run then asks it to *join* the run
(:meth:`LiveView.join`): the session creates a ``live`` node on that run's ROS domain
(an rclpy context of its own, the run's parameter file and rcl arguments) and announces
the run to its clients; after the run it *leaves* (:meth:`LiveView.leave`), destroying
that node and context, before the run's domain lease is released.

The control channel is a ``SOCK_SEQPACKET`` socket pair (one JSON object per packet,
request and reply in turn). With ``join`` the run's lease lock socket goes along
(``SCM_RIGHTS``): the session holds it while it is on the domain, so the domain stays
leased as long as any process of the run is on it, as for the run's own nodes
(:class:`~arm_controller.engines.isolation.DomainLease`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import select
import socket
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from arm_controller.engines.isolation import isolated_env
from arm_controller.engines.processes import ManagedProcess
from arm_controller.errors import ArmControllerError
from arm_sim.params import ConfigError

SESSION_MODULE = "arm_controller.nodes.live_session"
START_TIMEOUT = 60.0  # wall s: the session's first reply (imports, binding the port)
JOIN_TIMEOUT = 30.0  # wall s: a node on the run's domain, or the reason it could not be made
LEAVE_TIMEOUT = 3.0  # wall s: the run's node closed and its context shut down
_PACKET = 1 << 16


class LiveViewError(ArmControllerError, RuntimeError):
    """The live session died or did not answer: a line naming what it was asked and its log."""


def send(sock: socket.socket, message: Mapping[str, Any], fds: Sequence[int] = ()) -> None:
    """One JSON packet, with ``fds`` passed along (SCM_RIGHTS)."""
    socket.send_fds(sock, [json.dumps(message).encode()], list(fds))


def receive(sock: socket.socket, timeout: float | None) -> tuple[dict[str, Any] | None, list[int]]:
    """The next packet and the descriptors that came with it; ``(None, [])`` at EOF.

    Raises TimeoutError when nothing came within ``timeout`` s (None: wait).
    """
    ready, _, _ = select.select([sock], [], [], timeout)
    if not ready:
        raise TimeoutError
    data, fds, _flags, _addr = socket.recv_fds(sock, _PACKET, 4)
    if not data:
        for fd in fds:
            socket.close(fd)
        return None, []
    return json.loads(data), list(fds)


def check_port(host: str, port: int, key: str = "--live-port") -> None:
    """ConfigError when ``host:port`` cannot be bound now (port 0, any free port, always can).

    A quick check before anything is created; the session binds the port for real.
    """
    if port == 0:
        return
    probe = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does: TIME_WAIT is no obstacle
        probe.bind((host, port))
    except OSError as exc:
        why = "in use" if exc.errno == errno.EADDRINUSE else (exc.strerror or str(exc))
        raise ConfigError(key, f"cannot serve the live view on {host}:{port}: {why}; "
                               "choose another port (0: any free port)") from None
    finally:
        probe.close()


class LiveView:
    """The live session of one invocation; a context manager that always ends its process."""

    def __init__(self, params: Mapping[str, Any], log: Path) -> None:
        self.params = dict(params)  # the live node's parameters (arm_controller.nodes.live_node.LiveConfig)
        self.log = log
        self.process: ManagedProcess | None = None
        self.port = 0
        self._control: socket.socket | None = None
        self._run = ""

    def start(self) -> int:
        """Start the session and bind the port; the port served (ConfigError: it cannot serve)."""
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        env = isolated_env(0)  # discovery on localhost only; each run's domain id comes with its join
        del env["ROS_DOMAIN_ID"]
        self.log.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.process = ManagedProcess(
                [sys.executable, "-m", SESSION_MODULE, "--control-fd", str(child.fileno())], env=env,
                stdout=self.log, stderr=self.log, pass_fds=(child.fileno(),), exclusive=True, name="live",
                sigint_timeout=2.0, sigterm_timeout=1.0)
        finally:
            child.close()
        self._control = parent
        reply = self._ask({"op": "serve", "params": self.params}, (), START_TIMEOUT, "start")
        if reply.get("op") == "error":
            self.close()
            raise ConfigError("--live-port", str(reply.get("message")))
        self.port = int(reply["port"])
        return self.port

    @property
    def pid(self) -> int:
        """The session's PID (its process group)."""
        assert self.process is not None
        return self.process.pid

    def join(self, run: str, domain_id: int, lock_fd: int, params_file: Path, ros_args: Sequence[str]) -> None:
        """Serve run ``run`` (domain, its lease's lock, the live node's parameter file, rcl arguments)."""
        reply = self._ask({"op": "join", "run": run, "domain_id": domain_id, "params_file": str(params_file),
                           "ros_args": list(ros_args)}, (lock_fd,), JOIN_TIMEOUT, f"join {run}")
        if reply.get("op") == "error":
            raise LiveViewError(f"live view: cannot join {run}: {reply.get('message')}")
        self._run = run

    def leave(self) -> None:
        """Leave the current run (its node destroyed, its lock released); nothing if none."""
        run, self._run = self._run, ""
        if run and self.running():
            self._ask({"op": "leave"}, (), LEAVE_TIMEOUT, f"leave {run}")

    def running(self) -> bool:
        """Whether the session process is alive."""
        return self.process is not None and self.process.running()

    def _ask(self, message: Mapping[str, Any], fds: Sequence[int], timeout: float, what: str) -> dict[str, Any]:
        assert self._control is not None and self.process is not None
        try:
            send(self._control, message, fds)
            reply, extra = receive(self._control, timeout)
        except TimeoutError:
            raise LiveViewError(f"live view: no answer to {what} within {timeout:g} s; see {self.log}") from None
        except OSError as exc:  # the session is gone (EPIPE, ECONNRESET)
            reply, extra = None, []
            if not self.running():
                raise LiveViewError(f"live view: the session exited ({what}: {exc}); see {self.log}") from None
        for fd in extra:
            socket.close(fd)
        if reply is None:
            code = self.process.returncode
            raise LiveViewError(f"live view: the session ended (status {code}) at {what}; see {self.log}")
        return reply

    def close(self) -> None:
        """End the session (its server stopped within a second, SIGKILL after 3 s)."""
        if self._control is not None:
            self._control.close()  # EOF: the session leaves, stops its server and ends
            self._control = None
        if self.process is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):  # else signalled by stop()
                self.process.wait(timeout=1.5)
            self.process.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
