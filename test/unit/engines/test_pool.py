"""arm_controller.engines.pool: results from a dask cluster, awaited under the watch of its workers.

A fake client stands in for dask's, so that each way a cluster goes away happens at a
known moment: a task's result that never comes (its worker died after finishing it, so
dask computes it again, and no worker is left), a future cancelled (the scheduler lost),
a comm that closes while the result is fetched.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import CancelledError
from typing import Any

import pytest

pytest.importorskip("distributed")

from arm_controller.engines import pool

ADDRESS = "tcp://127.0.0.1:1"


class FakeFuture:
    def __init__(self, key: int, result: Callable[[], Any]) -> None:
        self.key, self.status, self._result = key, "finished", result

    def add_done_callback(self, callback: Callable[[FakeFuture], None]) -> None:
        callback(self)  # finished at once, as a task whose worker is gone already was

    def done(self) -> bool:
        return True

    def result(self, timeout: float | None = None) -> Any:
        assert timeout is not None, "a result awaited without a timeout can wait forever"
        return self._result()


class FakeClient:
    def __init__(self, result: Callable[[int], Callable[[], Any]], workers: Callable[[], dict[str, int]]) -> None:
        self._result, self._workers = result, workers
        self.cancelled: list[Any] = []

    def submit(self, fn: Callable[[int], Any], item: int, pure: bool = True) -> FakeFuture:
        return FakeFuture(item, self._result(item))

    def nthreads(self, callback_timeout: float | None = None) -> dict[str, int]:
        return self._workers()

    def cancel(self, futures: list[Any]) -> None:
        self.cancelled.extend(futures)


def _never() -> Any:
    raise TimeoutError  # what Future.result(timeout) raises while the task is not done


def _gone() -> dict[str, int]:
    raise OSError("connection refused")


def _run(client: FakeClient, said: list[str] | None = None) -> list[tuple[int, Any]]:
    """Every result of three tasks (worker timeout 0 s), what the map says going into ``said``."""
    return list(pool._dask_map(client, ADDRESS, lambda x: x, [0, 1, 2], 0.0, (said if said is not None else []).append))


def test_results_come_back_with_their_index() -> None:
    client = FakeClient(lambda i: (lambda: 10 * i), lambda: {"w": 1})
    assert sorted(_run(client)) == [(0, 0), (1, 10), (2, 20)]


def test_a_result_that_never_comes_without_workers_ends_after_the_timeout() -> None:
    said: list[str] = []
    with pytest.raises(pool.ClusterLost, match=r"has had no workers for 0 s \(--worker-timeout\)"):
        _run(FakeClient(lambda i: _never, lambda: {}), said)
    assert said == [f"the dask cluster at {ADDRESS} has no workers; waiting up to 0 s (--worker-timeout)"]


def test_a_result_that_is_late_while_workers_live_is_awaited() -> None:
    calls = {"n": 0}

    def late() -> Any:
        calls["n"] += 1
        if calls["n"] < 3:
            raise TimeoutError
        return "done"

    client = FakeClient(lambda i: late if i == 0 else (lambda: i), lambda: {"w": 1})
    assert sorted(_run(client)) == [(0, "done"), (1, 1), (2, 2)]


def test_a_cancelled_result_is_the_scheduler_lost() -> None:
    def cancelled() -> Any:
        raise CancelledError("lost")

    with pytest.raises(pool.ClusterLost, match=r"^lost the dask scheduler at tcp://127\.0\.0\.1:1$"):
        _run(FakeClient(lambda i: cancelled, lambda: {"w": 1}))


def test_a_comm_closed_while_fetching_is_the_scheduler_lost_when_it_does_not_answer() -> None:
    def reset() -> Any:
        raise ConnectionResetError(104, "Connection reset by peer")

    with pytest.raises(pool.ClusterLost, match=r"^lost the dask scheduler at "):
        _run(FakeClient(lambda i: reset, _gone))
    # A scheduler that still answers: the error is not a lost cluster, it is raised as it is.
    with pytest.raises(ConnectionResetError):
        _run(FakeClient(lambda i: reset, lambda: {"w": 1}))
