"""Graph isolation for experiments and tests (plain Python, no rclpy).

Every ROS 2 graph that a script or test starts must stay on this machine and
must not meet any other graph. Two measures do that:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps discovery on this host.
  ``ROS_LOCALHOST_ONLY`` is deprecated and, when set, overrides the range, so
  it is removed.
* A ``ROS_DOMAIN_ID`` of its own, held by a :class:`DomainLease` for as long as
  the graph lives, so concurrent experiments on one machine never share an id.

Domain ids
    The default range is 10..101 inclusive. Ids 0..9 are avoided because real
    robots and desktop ROS sessions commonly run on 0 (the default) or on small
    hand-picked ids. 101 is the largest id whose Fast DDS ports stay below the
    Linux ephemeral port range (Fast DDS uses ``7400 + 250 * domain + offset``).

Lock ports
    A lease is a TCP socket bound (and listening) on ``127.0.0.1`` at port
    ``port_base + domain_id``. The kernel lets only one socket hold a port, so
    the lock is atomic, works across processes, and disappears when the owning
    process dies (no stale lock files). The default base 61000 gives ports
    61010..61101: above every Fast DDS port for domains 0..232 (the highest,
    for domain 101, is about 32 900) and above the default Linux ephemeral
    range (32768..60999), so outgoing connections do not occupy them by chance.
    An id whose port is used by anything else is treated as taken.

Inherited leases
    A graph's nodes inherit the lock socket (:attr:`DomainLease.lock_fd`, passed with
    ``pass_fds``), so the port stays bound, and the id leased, for as long as any node
    of the graph lives, even one that outlived its parent.

Foreign participants
    An id on which any DDS participant is present is never leased. Fast DDS binds UDP
    ports ``7400 + 250 * d .. 7400 + 250 * d + 249`` for domain ``d`` (port base 7400,
    domain gain 250, participant gain 2); :func:`dds_sockets` finds them in
    ``/proc/net/udp`` and ``/proc/net/udp6`` and, when the owner is readable in
    ``/proc/<pid>/fd``, names the process that holds each one.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Self

from arm_controller.errors import ArmControllerError

__all__ = [
    "DEFAULT_DOMAIN_RANGE",
    "DEFAULT_PORT_BASE",
    "LOCALHOST_ENV",
    "REMOVED_ENV",
    "DdsSocket",
    "DomainLease",
    "NoFreeDomainError",
    "apply_to_current_process",
    "dds_port_range",
    "dds_sockets",
    "describe_participants",
    "isolated_env",
    "restore_env",
]

LOCALHOST_ENV: dict[str, str] = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
"""Variables that keep discovery on this host."""

REMOVED_ENV: tuple[str, ...] = ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS")
"""Variables removed from an isolated environment.

``ROS_LOCALHOST_ONLY`` is deprecated and overrides the discovery range;
``ROS_STATIC_PEERS`` would add peers on other hosts.
"""

DEFAULT_DOMAIN_RANGE: tuple[int, int] = (10, 101)
"""Inclusive range of domain ids a lease picks from by default."""

DEFAULT_PORT_BASE = 61000
"""Lock port of domain id ``d`` is ``DEFAULT_PORT_BASE + d``."""

_MAX_DOMAIN_ID = 232  # largest id the ROS 2 / DDS port mapping allows
_LOCK_HOST = "127.0.0.1"
# Fast DDS / RTPS well-known ports: PB + DG * domain + offset, offsets below DG.
_DDS_PORT_BASE = 7400
_DDS_DOMAIN_GAIN = 250
_PROC_NET_UDP = ("/proc/net/udp", "/proc/net/udp6")


class NoFreeDomainError(ArmControllerError, RuntimeError):
    """Raised when every domain id of the range is held by another lease or in use by DDS."""


@dataclass(frozen=True)
class DdsSocket:
    """A UDP socket bound in a domain's DDS port range; ``pid`` is None when its owner is unknown."""

    port: int
    pid: int | None = None
    command: str = ""

    def describe(self) -> str:
        """The socket in one phrase: its owner's pid and command and the port."""
        if self.pid is None:
            return f"port {self.port} (owner not visible)"
        return f"pid {self.pid} ({self.command or '?'}, port {self.port})"


def dds_port_range(domain_id: int) -> range:
    """The UDP ports Fast DDS binds for ``domain_id``."""
    first = _DDS_PORT_BASE + _DDS_DOMAIN_GAIN * domain_id
    return range(first, first + _DDS_DOMAIN_GAIN)


def _bound_udp() -> dict[int, set[str]]:
    """Local UDP port -> socket inodes, from /proc/net/udp and udp6 (this network namespace)."""
    ports: dict[int, set[str]] = {}
    for table in _PROC_NET_UDP:
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) < 10:
                continue
            port = int(fields[1].rsplit(":", 1)[1], 16)
            ports.setdefault(port, set()).add(fields[9])
    return ports


def _socket_owners(inodes: Collection[str]) -> dict[str, int]:
    """Socket inode -> PID, for the processes whose /proc/<pid>/fd this user may read."""
    owners: dict[str, int] = {}
    if not inodes:
        return owners
    wanted = {f"socket:[{inode}]" for inode in inodes}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fds = list((entry / "fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = str(fd.readlink())
            except OSError:
                continue
            if target in wanted:
                owners[target[8:-1]] = int(entry.name)
    return owners


def _command(pid: int) -> str:
    try:
        parts = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return ""
    return " ".join(p.decode(errors="replace") for p in parts if p)[:120]


def dds_sockets(domain_id: int, exclude_pids: Collection[int] = (), owners: bool = True) -> list[DdsSocket]:
    """UDP sockets bound in ``domain_id``'s DDS port range, except those of ``exclude_pids``.

    With ``owners`` the holding process of each socket is looked up (a scan of /proc,
    a few ms); a socket of ``exclude_pids`` (the graph's own nodes) is left out.
    """
    span = dds_port_range(domain_id)
    found = {port: inodes for port, inodes in _bound_udp().items() if port in span}
    if not owners:
        return [DdsSocket(port) for port in sorted(found)]
    by_inode = _socket_owners({inode for inodes in found.values() for inode in inodes})
    excluded = set(exclude_pids)
    result: list[DdsSocket] = []
    for port in sorted(found):
        for inode in sorted(found[port]):
            pid = by_inode.get(inode)
            if pid is not None and pid in excluded:
                continue
            result.append(DdsSocket(port, pid, _command(pid) if pid is not None else ""))
    return result


def describe_participants(domain_id: int, sockets: Collection[DdsSocket]) -> str:
    """One phrase naming the foreign DDS participants found on ``domain_id``."""
    pids = sorted({s.pid for s in sockets if s.pid is not None})
    named = [next(s for s in sockets if s.pid == pid).describe() for pid in pids]
    unknown = [str(s.port) for s in sockets if s.pid is None]
    parts = named + ([f"port(s) {', '.join(unknown)} of a process not visible to this user"] if unknown else [])
    return f"foreign DDS participant(s) on ROS_DOMAIN_ID {domain_id}: {'; '.join(parts)}"


def isolated_env(domain_id: int, base_env: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return a copy of ``base_env`` (default ``os.environ``) isolated on ``domain_id``."""
    if not 0 <= domain_id <= _MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..{_MAX_DOMAIN_ID}, got {domain_id}")
    env = dict(os.environ if base_env is None else base_env)
    for name in REMOVED_ENV:
        env.pop(name, None)
    env.update(LOCALHOST_ENV)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


class DomainLease:
    """Exclusive hold on a free ``ROS_DOMAIN_ID`` for the lifetime of the lease.

    Use as a context manager (or call :meth:`acquire` / :meth:`release`)::

        with DomainLease() as lease:
            subprocess.run(cmd, env=lease.env())
    """

    def __init__(
        self,
        id_range: tuple[int, int] = DEFAULT_DOMAIN_RANGE,
        *,
        preferred: int | None = None,
        port_base: int = DEFAULT_PORT_BASE,
    ) -> None:
        """Configure the lease; nothing is held until :meth:`acquire` or ``with``.

        ``id_range`` is inclusive. ``preferred`` (which may lie outside the
        range) is tried first; if it is taken, the range is scanned.
        """
        low, high = id_range
        if not 0 <= low <= high <= _MAX_DOMAIN_ID:
            raise ValueError(f"invalid domain id range {id_range!r} (must be within 0..{_MAX_DOMAIN_ID})")
        if preferred is not None and not 0 <= preferred <= _MAX_DOMAIN_ID:
            raise ValueError(f"preferred domain id {preferred} outside 0..{_MAX_DOMAIN_ID}")
        if not (port_base + low >= 1024 and port_base + high <= 65535):
            raise ValueError(f"lock ports {port_base + low}..{port_base + high} outside 1024..65535")
        self._range = (low, high)
        self._preferred = preferred
        self._port_base = port_base
        self._sock: socket.socket | None = None
        self._domain_id: int | None = None
        self.skipped_in_use: list[int] = []  # ids passed over because DDS ports were bound

    def _candidates(self) -> Iterator[int]:
        low, high = self._range
        if self._preferred is not None:
            yield self._preferred
        for domain_id in range(low, high + 1):
            if domain_id != self._preferred:
                yield domain_id

    def _try_lock(self, domain_id: int) -> socket.socket | None:
        port = self._port_base + domain_id
        if port > 65535:
            return None
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # No SO_REUSEADDR: a second bind of the same port must fail. Python
        # sockets are close-on-exec: only processes given lock_fd in pass_fds keep it.
        try:
            sock.bind((_LOCK_HOST, port))
            sock.listen(1)
        except OSError:
            sock.close()
            return None
        return sock

    def acquire(self) -> int:
        """Lock the first free domain id without DDS traffic and return it (idempotent).

        An id is free when its lock port can be bound and no UDP socket is bound in its
        DDS port range (a participant of another graph, an orphan, a user's node). The
        check comes after the lock, so a concurrent lease cannot slip in between.
        """
        if self._domain_id is not None:
            return self._domain_id
        self.skipped_in_use = []
        for domain_id in self._candidates():
            sock = self._try_lock(domain_id)
            if sock is None:
                continue
            if dds_sockets(domain_id, owners=False):
                sock.close()
                self.skipped_in_use.append(domain_id)
                continue
            self._sock = sock
            self._domain_id = domain_id
            return domain_id
        low, high = self._range
        in_use = f"; DDS participants present on {_id_list(self.skipped_in_use)}" if self.skipped_in_use else ""
        raise NoFreeDomainError(
            f"no free ROS_DOMAIN_ID in {low}..{high}"
            + (f" (preferred {self._preferred})" if self._preferred is not None else "")
            + f": every id is leased (lock ports {_LOCK_HOST}:{self._port_base + low}..{self._port_base + high})"
            + f" or in use{in_use}"
        )

    def release(self) -> None:
        """Give the domain id back (idempotent)."""
        if self._sock is not None:
            self._sock.close()
        self._sock = None
        self._domain_id = None

    @property
    def held(self) -> bool:
        """Whether the lease currently holds an id."""
        return self._domain_id is not None

    @property
    def domain_id(self) -> int:
        """The held domain id; raises ``RuntimeError`` when not held."""
        if self._domain_id is None:
            raise RuntimeError("DomainLease holds no domain id (use it as a context manager or call acquire())")
        return self._domain_id

    @property
    def lock_port(self) -> int:
        """TCP port on 127.0.0.1 that holds the lock."""
        return self._port_base + self.domain_id

    @property
    def lock_fd(self) -> int:
        """File descriptor of the lock socket: pass it to the graph's processes (``pass_fds``)
        so the id stays leased until the last of them exits."""
        if self._sock is None:
            raise RuntimeError("DomainLease holds no domain id")
        return self._sock.fileno()

    def env(self, base_env: Mapping[str, str] | None = None) -> dict[str, str]:
        """Copy of ``base_env`` (default ``os.environ``) isolated on the held id."""
        return isolated_env(self.domain_id, base_env)

    def __enter__(self) -> Self:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()

    def __del__(self) -> None:
        sock = getattr(self, "_sock", None)
        if sock is not None:
            sock.close()

    def __repr__(self) -> str:
        held = f"domain_id={self._domain_id}" if self._domain_id is not None else "not held"
        return f"DomainLease({held}, range={self._range[0]}..{self._range[1]})"


def _id_list(ids: list[int]) -> str:
    return ", ".join(str(i) for i in ids[:8]) + (f" and {len(ids) - 8} more" if len(ids) > 8 else "")


def apply_to_current_process(lease: DomainLease | int) -> dict[str, str | None]:
    """Isolate graphs created later in this process by editing ``os.environ``.

    rclpy reads these variables when a context is initialised
    (``rclpy.init``), so call this before it. Returns the previous values
    (``None`` = unset) so a caller can restore them with :func:`restore_env`.
    """
    domain_id = lease.domain_id if isinstance(lease, DomainLease) else lease
    target = isolated_env(domain_id)
    names = set(REMOVED_ENV) | set(LOCALHOST_ENV) | {"ROS_DOMAIN_ID"}
    previous = {name: os.environ.get(name) for name in names}
    for name in names:
        if name in target:
            os.environ[name] = target[name]
        else:
            os.environ.pop(name, None)
    return previous


def restore_env(previous: Mapping[str, str | None]) -> None:
    """Undo :func:`apply_to_current_process` given its return value."""
    for name, value in previous.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
