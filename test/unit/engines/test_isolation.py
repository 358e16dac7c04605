"""Tests of arm_controller.engines.isolation and arm_controller.engines.processes (no ROS graph)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arm_controller.engines.isolation import (
    DEFAULT_DOMAIN_RANGE,
    DomainLease,
    NoFreeDomainError,
    apply_to_current_process,
    isolated_env,
    restore_env,
)
from arm_controller.engines.processes import PARENT_PID_ENV, ManagedProcess, stop_all

# Test leases use their own lock ports so they neither block nor depend on real
# experiments running on this machine at the same time.
TEST_PORT_BASE = 63000


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def test_two_leases_get_distinct_ids() -> None:
    with DomainLease(port_base=TEST_PORT_BASE) as a, DomainLease(port_base=TEST_PORT_BASE) as b:
        assert a.domain_id != b.domain_id
        for lease in (a, b):
            assert DEFAULT_DOMAIN_RANGE[0] <= lease.domain_id <= DEFAULT_DOMAIN_RANGE[1]
            assert not _port_free(lease.lock_port)


def test_default_lease_range() -> None:
    with DomainLease() as lease:
        assert 10 <= lease.domain_id <= 101
        assert lease.lock_port == 61000 + lease.domain_id


def test_lease_releases_id_on_exit() -> None:
    with DomainLease(port_base=TEST_PORT_BASE) as lease:
        domain_id = lease.domain_id
        port = lease.lock_port
        assert lease.held
    assert not lease.held
    with pytest.raises(RuntimeError):
        _ = lease.domain_id
    assert _port_free(port)
    with DomainLease((domain_id, domain_id), port_base=TEST_PORT_BASE) as again:
        assert again.domain_id == domain_id


def test_preferred_and_exhausted() -> None:
    with DomainLease((40, 41), preferred=41, port_base=TEST_PORT_BASE) as first:
        assert first.domain_id == 41
        with DomainLease((40, 41), preferred=41, port_base=TEST_PORT_BASE) as second:
            assert second.domain_id == 40  # preferred taken: falls back to the range
            with pytest.raises(NoFreeDomainError, match=r"no free ROS_DOMAIN_ID in 40\.\.41"):
                DomainLease((40, 41), port_base=TEST_PORT_BASE).acquire()


def test_lease_is_exclusive_across_processes() -> None:
    with DomainLease((50, 50), port_base=TEST_PORT_BASE) as lease:
        code = (
            "import sys\n"
            "from arm_controller.engines.isolation import DomainLease, NoFreeDomainError\n"
            "try:\n"
            f"    DomainLease((50, 50), port_base={TEST_PORT_BASE}).acquire()\n"
            "except NoFreeDomainError:\n"
            "    sys.exit(3)\n"
        )
        root = Path(__file__).resolve().parents[3]
        result = subprocess.run([sys.executable, "-c", code], check=False, cwd=root, timeout=60)
        assert result.returncode == 3
        assert lease.domain_id == 50


def test_env_variables() -> None:
    base = {"ROS_LOCALHOST_ONLY": "1", "ROS_DOMAIN_ID": "0", "PATH": "/bin", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    with DomainLease(port_base=TEST_PORT_BASE) as lease:
        env = lease.env(base)
        assert env["ROS_DOMAIN_ID"] == str(lease.domain_id)
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert "ROS_LOCALHOST_ONLY" not in env
        assert env["PATH"] == "/bin"
    assert base["ROS_LOCALHOST_ONLY"] == "1"  # input not modified


def test_env_defaults_to_os_environ(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")
    monkeypatch.setenv("ARM_CONTROLLER_TEST_MARKER", "x")
    env = isolated_env(42)
    assert env["ARM_CONTROLLER_TEST_MARKER"] == "x"
    assert env["ROS_DOMAIN_ID"] == "42"
    assert "ROS_LOCALHOST_ONLY" not in env
    assert os.environ["ROS_LOCALHOST_ONLY"] == "1"  # os.environ not modified


def test_apply_to_current_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")
    monkeypatch.setenv("ROS_DOMAIN_ID", "3")
    with DomainLease(port_base=TEST_PORT_BASE) as lease:
        previous = apply_to_current_process(lease)
        assert os.environ["ROS_DOMAIN_ID"] == str(lease.domain_id)
        assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert "ROS_LOCALHOST_ONLY" not in os.environ
        restore_env(previous)
    assert os.environ["ROS_DOMAIN_ID"] == "3"
    assert os.environ["ROS_LOCALHOST_ONLY"] == "1"


def test_invalid_ids() -> None:
    with pytest.raises(ValueError):
        DomainLease((5, 300))
    with pytest.raises(ValueError):
        isolated_env(-1)


# ``sleep 60`` with SIGINT at its default (a background job of a non-interactive shell, as
# CI may start the suite, inherits SIGINT ignored).
SLEEP = [sys.executable, "-c", "import os, signal; signal.signal(signal.SIGINT, signal.SIG_DFL); "
         "os.execvp('sleep', ['sleep', '60'])"]


def _sleeping(pid: int) -> None:
    """Wait until ``pid`` runs ``sleep`` (SIGINT reset, exec'd)."""
    deadline = time.monotonic() + 10.0
    while Path(f"/proc/{pid}/comm").read_text().strip() != "sleep":
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_managed_process_ends_sleep_by_pid() -> None:
    with ManagedProcess(SLEEP) as proc:
        pid = proc.pid
        _sleeping(pid)
        assert proc.running()
        assert os.getpgid(pid) == pid  # leads its own process group
        start = time.monotonic()
        code = proc.stop()
    assert code == -signal.SIGINT
    assert time.monotonic() - start < 3.0
    assert not proc.running()
    assert _group_gone(pid)


def test_context_manager_ends_process_on_error() -> None:
    pid = -1
    with pytest.raises(KeyError), ManagedProcess(SLEEP) as proc:
        pid = proc.pid
        _sleeping(pid)
        raise KeyError("boom")
    assert proc.returncode == -signal.SIGINT
    assert _group_gone(pid)


_IGNORE_CODE = (
    "import signal, sys, time\n"
    "for name in sys.argv[1:]:\n"
    "    signal.signal(getattr(signal, name), signal.SIG_IGN)\n"
    "print('ready', flush=True)\n"
    "time.sleep(60)\n"
)


def _start_ignoring(*names: str) -> ManagedProcess:
    proc = ManagedProcess(
        [sys.executable, "-c", _IGNORE_CODE, *names],
        stdout=subprocess.PIPE,
        sigint_timeout=0.5,
        sigterm_timeout=0.5,
    )
    stdout = proc.popen.stdout
    assert stdout is not None
    assert stdout.readline().strip() == b"ready"  # handlers installed before signalling
    return proc


def test_sigint_ignoring_child_is_escalated_to_sigterm() -> None:
    with _start_ignoring("SIGINT") as proc:
        pid = proc.pid
        code = proc.stop()
    assert code == -signal.SIGTERM
    assert _group_gone(pid)


def test_child_ignoring_sigint_and_sigterm_is_killed() -> None:
    with _start_ignoring("SIGINT", "SIGTERM") as proc:
        pid = proc.pid
        code = proc.stop()
    assert code == -signal.SIGKILL
    assert _group_gone(pid)


def test_grandchildren_are_ended() -> None:
    # The shell ignores nothing, but its background sleep would outlive it
    # were only the shell's PID signalled.
    with ManagedProcess(["sh", "-c", "sleep 60 & echo $!; wait"], stdout=subprocess.PIPE) as proc:
        stdout = proc.popen.stdout
        assert stdout is not None
        grandchild = int(stdout.readline())
        pid = proc.pid
    assert proc.returncode is not None
    assert _group_gone(pid)
    with pytest.raises(ProcessLookupError):
        os.kill(grandchild, 0)


def test_process_that_exits_by_itself() -> None:
    with ManagedProcess([sys.executable, "-c", "raise SystemExit(7)"]) as proc:
        assert proc.wait(timeout=30) == 7
    assert proc.stop() == 7


def test_stop_all_signals_every_group_at_once() -> None:
    procs = [_start_ignoring("SIGINT") for _ in range(3)]  # each ends on SIGTERM only
    start = time.monotonic()
    times = stop_all(procs, signal.SIGTERM, timeout=2.0)
    elapsed = time.monotonic() - start
    assert set(times) == set(procs)
    assert all(p.returncode == -signal.SIGTERM for p in procs)
    assert elapsed < 1.0  # not one timeout per process in turn
    assert all(_group_gone(p.pid) for p in procs)


def test_stop_all_kills_what_ignores_the_signal() -> None:
    stubborn = _start_ignoring("SIGINT", "SIGTERM")
    polite = ManagedProcess(["sleep", "60"])
    times = stop_all([stubborn, polite], signal.SIGTERM, timeout=0.3, kill_timeout=2.0)
    assert stubborn.returncode == -signal.SIGKILL and polite.returncode == -signal.SIGTERM
    assert times[polite] < times[stubborn] < 2.5


_PARENT_OF_SLEEP = (
    "import sys, time\n"
    "from arm_controller.engines.processes import ManagedProcess\n"
    "child = ManagedProcess(['sleep', '60'])\n"
    "print(child.pid, flush=True)\n"
    "time.sleep(60)\n"
)


def test_child_dies_with_its_sigkilled_parent() -> None:
    # Any command, not only our nodes: the parent-death signal is armed between fork and exec.
    root = Path(__file__).resolve().parents[3]
    parent = subprocess.Popen([sys.executable, "-c", _PARENT_OF_SLEEP], cwd=root, stdout=subprocess.PIPE)
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        environ = Path(f"/proc/{child}/environ").read_bytes().split(b"\0")
        assert f"{PARENT_PID_ENV}={parent.pid}".encode() in environ
        parent.kill()
        parent.wait(timeout=10)
        deadline = time.monotonic() + 2.0
        while _running(child) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not _running(child)
    finally:
        parent.kill()
        parent.wait(timeout=10)
        if _running(child):
            os.kill(child, signal.SIGKILL)


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_lock_is_inherited_only_through_pass_fds() -> None:
    with DomainLease((62, 62), port_base=TEST_PORT_BASE) as lease:
        port = lease.lock_port
        plain = ManagedProcess(["sleep", "30"])  # close-on-exec: does not hold the lock
        holder = ManagedProcess(["sleep", "30"], pass_fds=(lease.lock_fd,))
    try:
        assert not _port_free(port)  # the holder keeps the domain leased
        holder.stop()
        assert _port_free(port)
    finally:
        plain.stop()
        holder.stop()
