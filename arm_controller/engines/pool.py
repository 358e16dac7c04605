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

A cluster that goes away mid-run raises :class:`ClusterLost` (one line naming the
scheduler) from :meth:`Executor.map_unordered`, after every result that came back was
yielded: the scheduler lost (dask cancels every future when the connection drops), or
no worker for ``worker_timeout`` seconds (the tasks would wait for one for ever; ``say``
gets a line when the last worker leaves and when one comes back), or a task whose
workers died under it (dask's ``KilledWorker``).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import queue
import re
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import CancelledError
from multiprocessing import resource_tracker
from multiprocessing.pool import Pool
from types import TracebackType
from typing import Any, Generic, TypeVar

from arm_sim.params import ConfigError

__all__ = ["WORKER_TIMEOUT_S", "ClusterLost", "Executor", "check_scheduler", "check_worker_timeout", "worker_init"]

T = TypeVar("T")
R = TypeVar("R")

# tcp://host:port, host:port, or another of dask's comm schemes (tls, inproc, ucx, ws).
_ADDRESS = re.compile(r"^((tcp|tls|inproc|ucx|ws|wss)://)?[^\s/:]+(:\d{1,5})?(/.*)?$")
CONNECT_TIMEOUT_S = 20.0
# How long a cluster may have no worker before the tools give up (--worker-timeout): a
# worker restarted by its nanny or a job scheduler is back well within a minute.
WORKER_TIMEOUT_S = 60.0
CLOSE_TIMEOUT_S = 5.0  # closing a client whose scheduler is gone must not wait for its reconnection
POLL_S = 1.0  # how often the worker count is asked while results are awaited


class ClusterLost(RuntimeError):
    """The dask cluster went away mid-run (the message names its scheduler)."""


def check_worker_timeout(value: float, option: str = "--worker-timeout") -> float:
    """``value`` when a finite number of seconds > 0 (else ConfigError naming ``option``)."""
    if not (value > 0 and value < float("inf")):
        raise ConfigError(option, f"got {value!r}; expected a number of seconds > 0")
    return value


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

    def __init__(self, jobs: int, scheduler: str | None = None, *, worker_timeout: float = WORKER_TIMEOUT_S,
                 say: Callable[[str], None] | None = None) -> None:
        self.jobs = jobs
        self.scheduler = scheduler
        self.worker_timeout = worker_timeout
        self.say = say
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
            self._client.close(timeout=CLOSE_TIMEOUT_S)
            self._client = None

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        """``(index, fn(items[index]))`` as each finishes (in order when inline)."""
        if self._client is not None:
            assert self.scheduler is not None
            yield from _dask_map(self._client, self.scheduler, fn, items, self.worker_timeout, self.say)
        elif self._pool is not None:
            yield from self._pool.imap_unordered(_Indexed(fn), list(enumerate(items)))
        else:
            for i, item in enumerate(items):
                yield i, fn(item)


def _connect(address: str) -> Any:
    """A dask client on the scheduler at ``address`` (ConfigError naming --scheduler when unreachable)."""
    from distributed import Client  # only when a cluster is asked for: it costs ~0.7 s to import

    # The client logs its reconnection attempts and failures; the tools say it in one line.
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)

    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError("--scheduler", f"cannot reach the dask scheduler at {address} ({reason})") from None


def _workers(client: Any) -> int | None:
    """The number of workers the scheduler knows (None: it did not answer within a poll)."""
    try:
        return len(client.nthreads(callback_timeout=10 * POLL_S))
    except Exception:  # the comm's errors (OSError, CommClosedError, a closed client, a timeout): no answer
        return None


def _dask_map(client: Any, address: str, fn: Callable[[T], R], items: Sequence[T], worker_timeout: float,
              say: Callable[[str], None] | None) -> Iterator[tuple[int, R]]:
    from distributed import KilledWorker

    futures = [client.submit(fn, item, pure=False) for item in items]
    index = {f.key: i for i, f in enumerate(futures)}
    done: queue.Queue[Any] = queue.Queue()
    for f in futures:
        f.add_done_callback(done.put)  # on dask's callback thread, when finished, erred or cancelled
    left = len(futures)
    alone_since: float | None = None  # when the cluster was first seen without a worker
    lost = False
    try:
        while left:
            try:
                future = done.get(timeout=POLL_S)
            except queue.Empty:
                alone_since = _watch_workers(client, address, worker_timeout, alone_since, say)
                continue
            left -= 1
            if future.status == "cancelled":  # the client cancels every future when the scheduler is lost
                lost = True
                raise ClusterLost(f"lost the dask scheduler at {address}")
            # A finished task's result lives on its worker: if that worker dies before the result is
            # fetched, dask computes the task again, so the wait goes on under the same watch.
            while True:
                try:
                    result = future.result(timeout=POLL_S)
                    break
                except TimeoutError:  # (asyncio's, the builtin since Python 3.11)
                    alone_since = _watch_workers(client, address, worker_timeout, alone_since, say)
                except CancelledError:  # the client cancels every future when the scheduler is lost
                    lost = True
                    raise ClusterLost(f"lost the dask scheduler at {address}") from None
                except OSError:  # the comm to the scheduler closed while the result was fetched
                    if _workers(client) is not None:
                        raise
                    lost = True
                    raise ClusterLost(f"lost the dask scheduler at {address}") from None
                except KilledWorker as exc:
                    raise ClusterLost(f"the dask cluster at {address}: workers died running a task ({exc})") from None
            yield index[future.key], result
    finally:
        if not lost:  # (a lost scheduler holds nothing to cancel)
            with contextlib.suppress(Exception):  # a client closed under us: nothing to cancel either
                client.cancel([f for f in futures if not f.done()])


def _watch_workers(client: Any, address: str, worker_timeout: float, alone_since: float | None,
                   say: Callable[[str], None] | None) -> float | None:
    """When the cluster has no worker (or its scheduler does not answer), say so and, after
    ``worker_timeout`` s of that, raise ClusterLost; returns since when it has been so (None: it has workers)."""
    n = _workers(client)
    now = time.monotonic()
    if n:
        if alone_since is not None and say is not None:
            say(f"the dask cluster at {address} has {n} worker(s) again")
        return None
    what = "has no workers" if n == 0 else "does not answer"
    if alone_since is None:
        if say is not None:
            say(f"the dask cluster at {address} {what}; waiting up to {worker_timeout:g} s (--worker-timeout)")
        return now
    if now - alone_since >= worker_timeout:
        raise ClusterLost(f"the dask cluster at {address} {'has had no workers' if n == 0 else 'has not answered'} "
                          f"for {worker_timeout:g} s (--worker-timeout)")
    return alone_since
