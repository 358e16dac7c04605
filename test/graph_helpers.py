"""Helpers of the fault, bad-input and scale-out tests (not collected: no test_ prefix).

Every graph lives on a domain of its own (:class:`DomainLease`), every node process is
a :class:`ManagedProcess` ended by its PID, and every wait is bounded.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from arm_controller.engines.graph import NODE_MODULES, write_parameter_file
from arm_controller.engines.isolation import DomainLease, apply_to_current_process, restore_env
from arm_controller.engines.processes import ManagedProcess
from arm_sim.params import to_parameters
from arm_sim.plant import PlantConfig

WAIT = 40.0  # wall s: the longest any single wait in these tests may take

# Fast DDS's own log line, e.g. "2026-12-25 03:55:35.742 [RTPS_TRANSPORT_SHM Error] Failed
# init_port fastdds_port7003: open_and_lock_file failed -> Function open_port_internal":
# the middleware writes it to stdout when nodes starting together race for a shared-memory
# port, then falls back to UDP. It is not the node's output, so line counts skip it.
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_FASTDDS_LOG = re.compile(r"^\d{4}-\d\d-\d\d [\d:.]+ \[[A-Z0-9_]+ (Error|Warning|Info)\] .* -> Function \w+$")


def output_lines(text: str) -> list[str]:
    """The non-blank lines of a node's output, without the middleware's own log lines."""
    return [line for line in text.splitlines() if line.strip() and not _FASTDDS_LOG.match(_ANSI.sub("", line))]


class Graph:
    """Node processes on one leased domain, their logs in ``directory``; all stopped on exit."""

    def __init__(self, directory: Path, lease: DomainLease, env: Mapping[str, str] | None = None,
                 prefix: tuple[str, ...] = ()) -> None:
        self.directory = directory
        self.lease = lease
        self.env = dict(env) if env is not None else lease.env()
        self.prefix = prefix  # e.g. ("ip", "netns", "exec", NAME)
        self.procs: dict[str, ManagedProcess] = {}
        directory.mkdir(parents=True, exist_ok=True)

    def start(self, node: str, values: Mapping[str, Any], name: str | None = None,
              prefix: tuple[str, ...] | None = None, env: Mapping[str, str] | None = None,
              ros_args: Sequence[str] = (), key: str | None = None) -> ManagedProcess:
        """``key``: the parameter file's section (default ``node``; ``/ns/node`` under a namespace)."""
        name = name or node
        params = write_parameter_file(self.directory / f"{name}.yaml", key or node, values)
        cmd = [*(self.prefix if prefix is None else prefix), sys.executable, "-m", NODE_MODULES[node],
               "--ros-args", *ros_args, "--params-file", str(params)]
        log = self.directory / f"{name}.log"
        proc = ManagedProcess(cmd, env=env or self.env, stdout=log, stderr=log)
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        path = self.directory / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def wait_log(self, name: str, pattern: str, timeout: float = WAIT) -> re.Match[str]:
        deadline = time.monotonic() + timeout
        while True:
            match = re.search(pattern, self.log(name))
            if match:
                return match
            proc = self.procs[name]
            if not proc.running() or time.monotonic() > deadline:
                raise AssertionError(f"{name}: no {pattern!r} in the log (exit {proc.returncode}):\n{self.log(name)}")
            time.sleep(0.02)

    def wait_exit(self, name: str, timeout: float = WAIT) -> int:
        try:
            return self.procs[name].wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{name} did not exit within {timeout:g} s:\n{self.log(name)}") from None

    def stop(self, name: str) -> int:
        return self.procs[name].stop()

    def close(self) -> None:
        for proc in reversed(list(self.procs.values())):
            proc.stop()

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def plant_values(config: PlantConfig, **node: Any) -> dict[str, Any]:
    return {**to_parameters(config), **node}


@contextmanager
def probe(lease: DomainLease) -> Iterator[Any]:
    """An rclpy node in this process on the lease's domain (its own context), spun by ``spin_until``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    previous = apply_to_current_process(lease)  # rcl reads the discovery range at init
    try:
        rclpy.init(context=context, domain_id=lease.domain_id)
    finally:
        restore_env(previous)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node("test_probe", context=context, start_parameter_services=False)
    executor.add_node(node)

    def spin_until(done: Callable[[], bool], timeout: float = WAIT, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f"probe: timed out waiting for {what}")
            executor.spin_once(timeout_sec=0.01)

    def call(client: Any, request: Any, timeout: float = WAIT, answer_timeout: float = 2.0) -> Any:
        """Call a service whose request may be repeated, sending it again while no answer comes.

        An answer can be lost just after discovery (``arm_controller.nodes.lifecycle_client``).
        """
        spin_until(client.service_is_ready, timeout, f"{client.srv_name}")
        deadline = time.monotonic() + timeout
        while True:
            future = client.call_async(request)
            resend = min(deadline, time.monotonic() + answer_timeout)
            while not future.done() and time.monotonic() < resend:
                executor.spin_once(timeout_sec=0.01)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                raise AssertionError(f"probe: timed out waiting for an answer of {client.srv_name}")

    node.spin_until = spin_until  # type: ignore[attr-defined]
    node.call = call  # type: ignore[attr-defined]
    try:
        yield node
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()


def wait_file_size(path_glob: Callable[[], list[Path]], size: int, proc: ManagedProcess, timeout: float = WAIT) -> None:
    deadline = time.monotonic() + timeout
    while True:
        files = path_glob()
        if files and files[0].stat().st_size >= size:
            return
        assert proc.running(), f"process ended with {proc.returncode} before the bag reached {size} bytes"
        assert time.monotonic() < deadline, f"the bag did not reach {size} bytes within {timeout:g} s"
        time.sleep(0.02)
