"""arm_controller.nodes.runtime: the spin loop, stop flag and start-up error handling, directly.

rclpy runs in this process on a leased domain (DomainLease, LOCALHOST discovery), each
test with a context it shuts down.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node

from arm_controller.cli.common import EXIT_BAD_INPUT
from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.processes import PARENT_PID_ENV
from arm_controller.nodes import runtime
from arm_sim.params import ConfigError


def test_a_signal_sets_the_stop_flag_only_while_installed() -> None:
    before = signal.getsignal(signal.SIGHUP)
    stop = runtime.StopFlag()
    with stop.installed():
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGHUP)
        assert stop.requested and stop.reason == "SIGHUP" and stop.signum == signal.SIGHUP
        os.kill(os.getpid(), signal.SIGTERM)  # the first signal is the reason
        assert stop.reason == "SIGHUP"
    assert signal.getsignal(signal.SIGHUP) is before


def test_the_stop_flag_is_set_when_the_starting_tool_is_gone(monkeypatch: pytest.MonkeyPatch) -> None:
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    monkeypatch.setenv(PARENT_PID_ENV, str(gone.pid))
    stop = runtime.StopFlag()
    assert stop.requested and stop.signum == signal.SIGTERM
    assert stop.reason == f"its parent (pid {gone.pid}) is gone"
    monkeypatch.setenv(PARENT_PID_ENV, str(os.getppid()))  # the direct parent, alive
    assert not runtime.StopFlag().requested
    monkeypatch.delenv(PARENT_PID_ENV)
    assert not runtime.StopFlag().requested


def _params_error(path: str) -> RCLError:
    return RCLError(f"Couldn't parse params file: '--params-file {path}'. Error: Error parsing a event near "
                    "line 1, at /tmp/rcl/src/rcl_yaml_param_parser/parser.c:123")


def test_init_error_names_the_params_file_and_why(tmp_path: Path) -> None:
    missing = tmp_path / "none.yaml"
    assert runtime.init_error(_params_error(str(missing))) == f"--params-file {missing}: no such file"
    assert runtime.init_error(_params_error(str(tmp_path))) == f"--params-file {tmp_path}: is a directory"
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: [\n")
    assert runtime.init_error(_params_error(str(bad))) == (
        f"--params-file {bad}: not a valid ROS parameter file (Error parsing a event near line 1)")
    assert runtime.init_error(RCLError("something else, at /src/x.c:1")) == "cannot initialise ROS: something else"


def test_init_rclpy_refuses_a_missing_params_file_in_one_line(
        leased: DomainLease, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.yaml"
    assert not runtime.init_rclpy(["prog", "--ros-args", "--params-file", str(missing)])
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"--params-file {missing}: no such file"), err
    assert not rclpy.ok()


class Finishing(Node):
    """A node that is done after ``ticks`` timer callbacks, with an exit code, recording close()."""

    closed: list[str] = []  # noqa: RUF012 - shared on purpose: the node is gone when the test looks

    def __init__(self, ticks: int = 3, exit_code: int = 5) -> None:
        super().__init__("finishing")
        self.done = False
        self.exit_code = exit_code
        self.interrupted = False
        self.ticks = ticks
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self.ticks -= 1
        self.done = self.ticks <= 0

    def close(self) -> None:
        Finishing.closed.append(f"closed, interrupted={self.interrupted}")


def test_run_node_spins_until_done_closes_and_returns_the_exit_code(leased: DomainLease) -> None:
    Finishing.closed.clear()
    started = time.monotonic()
    assert runtime.run_node(Finishing, [], period=0.02) == 5
    assert time.monotonic() - started < 5.0
    assert Finishing.closed == ["closed, interrupted=False"]
    assert not rclpy.ok()  # shut down after close()


def test_run_node_turns_a_bad_parameter_into_one_line_and_exit_2(
        leased: DomainLease, capfd: pytest.CaptureFixture[str]) -> None:
    def make() -> Node:
        raise ConfigError("gain", "got -1.0; expected a float in [0, 10]", "node 'sample'")

    assert runtime.run_node(make, []) == EXIT_BAD_INPUT
    err = capfd.readouterr().err.strip().splitlines()
    assert err == [f"{runtime.prog_name()}: node 'sample': parameter 'gain': got -1.0; expected a float in [0, 10]"]
    assert not rclpy.ok()


def test_run_node_refuses_an_undeclared_override(leased: DomainLease, capfd: pytest.CaptureFixture[str]) -> None:
    assert runtime.run_node(Finishing, ["prog", "--ros-args", "-p", "tiks:=3"]) == EXIT_BAD_INPUT
    err = capfd.readouterr().err
    assert "'tiks'" in err and "not a parameter of node 'finishing'" in err


def test_spin_while_stops_when_told_even_under_a_steady_stream(leased: DomainLease) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=leased.domain_id)
    try:
        node = Node("busy", context=context)
        count = [0]

        def busy() -> None:
            count[0] += 1

        node.create_timer(0.0005, busy)  # events all the time
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 0.3
        runtime.spin_while(executor, node, lambda: time.monotonic() < deadline, period=0.05)
        assert time.monotonic() - deadline < 1.0 and count[0] > 10
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        context.try_shutdown()
