"""Where many independent runs go: this process, local worker processes, or a dask cluster.

:class:`Executor` maps a picklable module-level function over items and yields
``(index, result)`` as each finishes:

- ``jobs <= 1`` and no scheduler: one after another, in this process;
- ``jobs > 1``: that many worker processes started by spawn (each imports the function's
  module); a worker ignores SIGINT and SIGHUP, which reach the whole process group, and
  leaves them to the parent, which stops the pool (SIGTERM) on the way out;
- ``scheduler``: the workers of an existing dask cluster (``tcp://host:port``). The
  parent stays the only place that decides; the workers only evaluate. On the way out
  (an interrupt too) the pending futures are cancelled and the client closed; the
  cluster itself is left running. The workers must have this package installed.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import re
import signal
from collections.abc import Callable, Iterator, Sequence
from multiprocessing import resource_tracker
from multiprocessing.pool import Pool
from types import TracebackType
from typing import Any, Generic, TypeVar

from arm_sim.params import ConfigError

__all__ = ["Executor", "check_scheduler", "worker_init"]

T = TypeVar("T")
R = TypeVar("R")

# tcp://host:port, host:port, or another of dask's comm schemes (tls, inproc, ucx, ws).
_ADDRESS = re.compile(r"^((tcp|tls|inproc|ucx|ws|wss)://)?[^\s/:]+(:\d{1,5})?(/.*)?$")
CONNECT_TIMEOUT_S = 20.0


def check_scheduler(address: str, option: str = "--scheduler") -> str:
    """``address`` when it reads as a dask scheduler address (else ConfigError naming ``option``)."""
    if not _ADDRESS.match(address):
        raise ConfigError(option, f"got {address!r}; expected a dask scheduler address such as tcp://host:8786")
    return address


def worker_init() -> None:
    """A worker leaves SIGINT and SIGHUP (Ctrl-C, a closed terminal reach the whole group) to
    the parent, which stops the pool (SIGTERM) and prints the one line; and it gets SIGTERM
    when the parent dies, even by SIGKILL (Linux ``PR_SET_PDEATHSIG``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _start_resource_tracker() -> None:
    # multiprocessing's resource tracker ignores SIGINT and SIGTERM but dies of a SIGHUP
    # to the group and is relaunched with tracebacks: started here, it inherits SIG_IGN.
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        resource_tracker.ensure_running()
    finally:
        signal.signal(signal.SIGHUP, previous)


class _Indexed(Generic[T, R]):
    """``fn`` applied to ``(index, item)``, returning ``(index, result)`` (picklable when ``fn`` is)."""

    def __init__(self, fn: Callable[[T], R]) -> None:
        self.fn = fn

    def __call__(self, pair: tuple[int, T]) -> tuple[int, R]:
        return pair[0], self.fn(pair[1])


class Executor:
    """Runs of one invocation: inline, on ``jobs`` local processes, or on a dask cluster."""

    def __init__(self, jobs: int, scheduler: str | None = None) -> None:
        self.jobs = jobs
        self.scheduler = scheduler
        self._pool: Pool | None = None
        self._client: Any = None

    @property
    def where(self) -> str:
        """Where the runs go, for a log line."""
        if self.scheduler:
            return f"the dask cluster at {self.scheduler}"
        return f"{self.jobs} process(es)" if self.jobs > 1 else "this process"

    def __enter__(self) -> Executor:
        if self.scheduler:
            self._client = _connect(self.scheduler)
        elif self.jobs > 1:
            _start_resource_tracker()
            self._pool = multiprocessing.get_context("spawn").Pool(self.jobs, initializer=worker_init)
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if self._pool is not None:
            self._pool.terminate()  # SIGTERM to every worker, as multiprocessing's own `with` does
            self._pool.join()
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        """``(index, fn(items[index]))`` as each finishes (in order when inline)."""
        if self._client is not None:
            yield from _dask_map(self._client, fn, items)
        elif self._pool is not None:
            yield from self._pool.imap_unordered(_Indexed(fn), list(enumerate(items)))
        else:
            for i, item in enumerate(items):
                yield i, fn(item)


def _connect(address: str) -> Any:
    """A dask client on the scheduler at ``address`` (ConfigError naming --scheduler when unreachable)."""
    from distributed import Client  # only when a cluster is asked for: it costs ~0.7 s to import

    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError("--scheduler", f"cannot reach the dask scheduler at {address} ({reason})") from None


def _dask_map(client: Any, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
    from distributed import as_completed

    futures = [client.submit(fn, item, pure=False) for item in items]
    index = {f.key: i for i, f in enumerate(futures)}
    try:
        for future, result in as_completed(futures, loop=client.loop, with_results=True):  # type: ignore[no-untyped-call]
            yield index[future.key], result
    finally:
        client.cancel([f for f in futures if not f.done()])
