"""Issue 9, lifecycle and domains: no orphan node, no shared domain, no traceback on a signal.

Each tool or node is started in a session of its own on a leased domain, signalled once
it runs, and every process it started is followed by PID (and start time, so a reused
PID is not mistaken for it) until it is gone. Every wait is bounded; anything left at
the end is killed by PID. The measured stop times are attached as ``record_property``
(``stop_s``) and printed with ``-s``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import pytest
from graph_helpers import Graph, output_lines, plant_values, probe

from arm_controller.bags.runstatus import read_status
from arm_controller.cli import experiment
from arm_controller.engines import graph
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import RunFailed
from arm_controller.engines.isolation import DomainLease, NoFreeDomainError, dds_port_range, dds_sockets, isolated_env
from arm_controller.engines.processes import PARENT_PID_ENV, ManagedProcess
from arm_controller.paths import config_dir

ROOT = Path(__file__).resolve().parents[2]
TEST_PORT_BASE = 63000  # lock ports of the leases made here by hand (see test_isolation)
WAIT = 40.0  # wall s: the longest any start-up wait may take
NODE_STOP_S = 1.0  # a node exits within this of SIGINT / SIGTERM / SIGHUP
TOOL_STOP_S = 2.0  # every process a tool started is gone within this of the signal


# -- following processes by PID -------------------------------------------------------------

def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text.rsplit(")", 1)[1].split()


def _identity(pid: int) -> str | None:
    """The process's start time: with the PID it names one process, never a reused PID."""
    fields = _stat(pid)
    return fields[19] if fields is not None else None


def _alive(pid: int, identity: str | None) -> bool:
    fields = _stat(pid)
    return fields is not None and fields[19] == identity and fields[0] != "Z"


def _descendants(pid: int) -> dict[int, str | None]:
    """PID -> identity of every live descendant of ``pid`` (from /proc/<pid>/task/*/children)."""
    found: dict[int, str | None] = {}
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = list(Path(f"/proc/{parent}/task").iterdir())
        except OSError:
            continue
        for task in tasks:
            try:
                children = [int(c) for c in (task / "children").read_text().split()]
            except OSError:
                continue
            for child in children:
                if child not in found:
                    found[child] = _identity(child)
                    todo.append(child)
    return found


def _wait_gone(procs: dict[int, str | None], since: float, timeout: float) -> dict[int, float]:
    """Seconds from ``since`` until each process was gone (those still alive at ``timeout`` missing)."""
    gone: dict[int, float] = {}
    while len(gone) < len(procs) and time.monotonic() - since < timeout:
        for pid, identity in procs.items():
            if pid not in gone and not _alive(pid, identity):
                gone[pid] = time.monotonic() - since
        time.sleep(0.005)
    return gone


def _kill_left(procs: dict[int, str | None]) -> None:
    for pid, identity in procs.items():
        if _alive(pid, identity):
            os.kill(pid, signal.SIGKILL)


def _wait_for(what: str, condition: Callable[[], object], proc: subprocess.Popen[bytes],
              timeout: float = WAIT) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            _, err = proc.communicate(timeout=5)
            raise AssertionError(f"ended ({proc.returncode}) before {what}:\n{err.decode(errors='replace')}")
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} within {timeout:g} s")
        time.sleep(0.02)


@contextmanager
def _tool(cmd: list[str], env: dict[str, str] | None = None) -> Iterator[subprocess.Popen[bytes]]:
    """``cmd`` in a session of its own; it and every descendant still alive are killed on exit."""
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    seen: dict[int, str | None] = {}
    try:
        yield proc
    finally:
        seen.update(_descendants(proc.pid))
        if proc.poll() is None:
            seen.update(_descendants(proc.pid))
            proc.kill()
        proc.communicate(timeout=10)
        _kill_left(seen)


def _experiment(engine: str, output: Path | None, duration: float = 2.0) -> list[str]:
    cmd = [sys.executable, "-m", "arm_controller.cli.experiment", "--engine", engine, "--controllers", "pid",
           "--trajectories", "periodic", "--duration", str(duration), "--no-progress"]
    return cmd + (["--output-dir", str(output)] if output is not None else [])


def _signal_experiment(engine: str, sig: signal.Signals, tmp_path: Path) -> tuple[int, str, float, int, Path]:
    """Start arm-experiment, signal it while the run goes on; (exit code, stderr, stop time, children, bag)."""
    out = tmp_path / "runs"
    nodes = 1 if engine == "composed" else 3
    log = out / "logs" / ("pid-periodic-composed.log" if engine == "composed" else "pid-periodic-plant.log")
    with _tool(_experiment(engine, out)) as proc:
        def running() -> bool:
            return len(_descendants(proc.pid)) >= nodes and log.exists() and "starting the run" in log.read_text()

        _wait_for("running graph", running, proc)
        time.sleep(0.3)  # a few thousand steps into the run
        children = _descendants(proc.pid)
        assert len(children) >= nodes
        t0 = time.monotonic()
        os.kill(proc.pid, sig)
        gone = _wait_gone(children, t0, 10.0)
        try:
            code = proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            code = -999
        _, err = proc.communicate(timeout=10)
    assert len(gone) == len(children), f"still alive 10 s after {sig.name}: {set(children) - set(gone)}"
    return code, err.decode(errors="replace"), max(gone.values()), len(children), out / "pid-periodic"


def _one_line(stderr: str, *, allowed_before: tuple[str, ...] = ()) -> str:
    assert "Traceback" not in stderr, stderr
    lines = output_lines(stderr)
    extra = [line for line in lines[:-1] if not line.startswith(allowed_before)] if allowed_before else lines[:-1]
    assert lines and not extra, f"expected one line, got:\n{stderr}"
    return lines[-1]


# -- arm-experiment on a signal -----------------------------------------------------------------

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_experiment_signal_stops_the_graph(sig: signal.Signals, tmp_path: Path, record_property: object) -> None:
    code, stderr, stop_s, children, bag = _signal_experiment("graph", sig, tmp_path)
    record_property("stop_s", round(stop_s, 3))  # type: ignore[operator]
    print(f"graph {sig.name}: {children} children gone {stop_s:.2f} s after the signal, exit {code}")
    assert code == 128 + sig
    assert stop_s <= TOOL_STOP_S
    line = _one_line(stderr, allowed_before=("arm-experiment: bags go to",))
    assert line.startswith(f"arm-experiment: pid-periodic interrupted by {sig.name} at sim t = "), line
    assert str(bag) in line and "finished 0 of 1 run(s)" in line
    assert "killed" not in line  # every node ended by itself on SIGTERM
    status = read_status(bag)
    assert status is not None and status.status == "interrupted", status
    assert 0 < status.recorded_steps < status.planned_steps == 20000
    for log in (bag.parent / "logs").glob("*.log"):
        text = log.read_text()
        assert "Traceback" not in text and "stopping: SIGTERM" in text, (log, text)


def test_experiment_sigkill_takes_the_graph_with_it(tmp_path: Path, record_property: object) -> None:
    code, _, stop_s, children, _ = _signal_experiment("graph", signal.SIGKILL, tmp_path)
    record_property("stop_s", round(stop_s, 3))  # type: ignore[operator]
    print(f"graph SIGKILL: {children} children gone {stop_s:.2f} s after the signal")
    assert code == -signal.SIGKILL
    assert children == 3
    assert stop_s <= TOOL_STOP_S


def test_composed_engine_stops_on_sigterm(tmp_path: Path, record_property: object) -> None:
    code, stderr, stop_s, _, bag = _signal_experiment("composed", signal.SIGTERM, tmp_path)
    record_property("stop_s", round(stop_s, 3))  # type: ignore[operator]
    print(f"composed SIGTERM: gone {stop_s:.2f} s after the signal, exit {code}")
    assert code == 143
    assert stop_s <= TOOL_STOP_S
    line = _one_line(stderr, allowed_before=("arm-experiment: bags go to",))
    assert "pid-periodic interrupted by SIGTERM" in line and str(bag) in line, line
    status = read_status(bag)
    assert status is not None and status.status == "interrupted"


def test_inprocess_engine_sigint_is_one_line() -> None:
    # stderr on a terminal, as at Ctrl-C: the progress bar shows once the run has lasted a second,
    # so the signal lands in the run (a fixed sleep raced the imports on a loaded machine).
    import pty
    import select

    master, slave = pty.openpty()
    cmd = [*_experiment("inprocess", None, duration=120.0)]
    cmd.remove("--no-progress")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    os.close(slave)
    shown = b""

    def read(timeout: float) -> bool:
        nonlocal shown
        ready, _, _ = select.select([master], [], [], timeout)
        if not ready:
            return False
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the tool ended: the terminal's other side is closed
            return False
        shown += chunk
        return bool(chunk)

    try:
        deadline = time.monotonic() + WAIT
        while b" s sim," not in shown:
            assert time.monotonic() < deadline and proc.poll() is None, shown
            read(0.1)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=10)
        stop_s = time.monotonic() - t0
        while read(0.5):
            pass
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
        os.close(master)
    print(f"inprocess SIGINT: exit {code} {stop_s:.2f} s after the signal")
    assert code == 130, shown
    assert stop_s <= TOOL_STOP_S
    text = shown.decode(errors="replace")
    assert "\r\033[K" in text, text  # the bar cleared before the line
    line = _one_line(text.rsplit("\033[K", 1)[1].replace("\r", ""))
    assert line.startswith("arm-experiment: pid/periodic interrupted by SIGINT at sim t = "), line
    assert "finished 0 of 1 run(s)" in line


# -- each node alone --------------------------------------------------------------------------

NODE_READY = {
    "plant": "plant ready", "controller": "controller 'pid' ready", "recorder": "recording ",
    "live": "live view on ws://",
}


@pytest.mark.parametrize(("node", "sig"), [
    ("plant", signal.SIGINT), ("plant", signal.SIGTERM), ("plant", signal.SIGHUP),
    ("controller", signal.SIGINT), ("controller", signal.SIGTERM),
    ("recorder", signal.SIGINT), ("recorder", signal.SIGTERM),
    ("live", signal.SIGINT), ("live", signal.SIGTERM),
], ids=lambda v: v if isinstance(v, str) else v.name)
def test_node_exits_within_1s_of_a_signal(node: str, sig: signal.Signals, tmp_path: Path,
                                          record_property: object) -> None:
    args = {"plant": [], "controller": ["-p", "controller_type:=pid"],
            "recorder": ["-p", f"output:={tmp_path / 'bag'}"], "live": ["-p", "port:=0"]}[node]
    log = tmp_path / f"{node}.log"
    cmd = [sys.executable, "-m", graph.NODE_MODULES[node], "--ros-args", *args]
    with DomainLease() as lease, ManagedProcess(cmd, env=lease.env(), stdout=log, stderr=log) as proc:
        deadline = time.monotonic() + WAIT
        while NODE_READY[node] not in log.read_text():
            assert proc.running() and time.monotonic() < deadline, log.read_text()
            time.sleep(0.02)
        time.sleep(0.2)
        t0 = time.monotonic()
        proc.popen.send_signal(sig)
        code = proc.wait(timeout=10)
        stop_s = time.monotonic() - t0
    record_property("stop_s", round(stop_s, 3))  # type: ignore[operator]
    text = log.read_text()
    print(f"{node} {sig.name}: exit {code} after {stop_s:.2f} s")
    assert code == 0, text
    assert stop_s <= NODE_STOP_S, text
    assert "Traceback" not in text and f"stopping: {sig.name}" in text, text


_PARENT = """
import sys, time
from arm_controller.engines.processes import ManagedProcess
child = ManagedProcess(sys.argv[2:], stdout=sys.argv[1], stderr=sys.argv[1], die_with_parent={arm})
print(child.pid, flush=True)
time.sleep(60)
"""


@pytest.mark.parametrize("armed", [True, False], ids=["pdeathsig", "parent-watch"])
def test_node_dies_with_its_sigkilled_parent(armed: bool, tmp_path: Path, record_property: object) -> None:
    """PR_SET_PDEATHSIG, and (without it) the spin loop's watch on ARM_CONTROLLER_PARENT_PID."""
    log = tmp_path / "controller.log"
    with DomainLease() as lease, _tool([sys.executable, "-c", _PARENT.format(arm=armed), str(log), sys.executable,
                                        "-m", graph.NODE_MODULES["controller"]], env=lease.env()) as parent:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        identity = _identity(child)
        _wait_for("controller ready", lambda: log.exists() and "ready" in log.read_text(), parent)
        environ = Path(f"/proc/{child}/environ").read_bytes().split(b"\0")
        assert f"{PARENT_PID_ENV}={parent.pid}".encode() in environ
        t0 = time.monotonic()
        os.kill(parent.pid, signal.SIGKILL)
        gone = _wait_gone({child: identity}, t0, 10.0)
    assert child in gone, log.read_text()
    record_property("stop_s", round(gone[child], 3))  # type: ignore[operator]
    print(f"orphan ({'pdeathsig' if armed else 'parent watch'}): gone {gone[child]:.2f} s after SIGKILL of its parent")
    assert gone[child] <= TOOL_STOP_S
    text = log.read_text()
    assert "Traceback" not in text
    assert ("stopping: SIGTERM" if armed else "stopping: its parent") in text, text


# -- domains -------------------------------------------------------------------------------------

def test_lease_is_held_by_an_orphan_that_inherited_it() -> None:
    lease = DomainLease((60, 60), port_base=TEST_PORT_BASE)
    lease.acquire()
    holder = ManagedProcess(["sleep", "30"], pass_fds=(lease.lock_fd,), die_with_parent=False)
    try:
        lease.release()  # the tool is gone; its child still holds the lock
        with pytest.raises(NoFreeDomainError):
            DomainLease((60, 60), port_base=TEST_PORT_BASE).acquire()
    finally:
        holder.stop()
    with DomainLease((60, 60), port_base=TEST_PORT_BASE) as again:
        assert again.domain_id == 60


_FOREIGN = """
import sys, time, rclpy
rclpy.init()
node = rclpy.create_node("users_own_controller")
print("up", flush=True)
time.sleep(60)
"""


def test_domain_with_a_foreign_participant_is_skipped() -> None:
    with DomainLease() as picked:  # a domain nobody uses, to put the foreign node on
        domain = picked.domain_id
    env = isolated_env(domain)
    with _tool([sys.executable, "-c", _FOREIGN], env=env) as foreign:
        assert foreign.stdout is not None
        assert foreign.stdout.readline().strip() == b"up"
        _wait_for("DDS ports", lambda: dds_sockets(domain, owners=False), foreign)
        sockets = dds_sockets(domain)
        assert sockets and all(s.port in dds_port_range(domain) for s in sockets)
        assert foreign.pid in {s.pid for s in sockets}  # named by its owner
        with DomainLease(preferred=domain) as lease:
            assert lease.domain_id != domain
            assert domain in lease.skipped_in_use
        with pytest.raises(NoFreeDomainError, match=rf"DDS participants present on {domain}"):
            DomainLease((domain, domain), port_base=TEST_PORT_BASE).acquire()


def test_plant_aborts_when_a_foreign_node_joins_its_graph(tmp_path: Path) -> None:
    plant = load_plant(config_dir(), {"duration": 2.0, "seed": 0})
    with DomainLease() as lease, Graph(tmp_path, lease) as g, probe(lease):  # probe: the foreign node
        g.start("controller", {"controller_type": "pid"})
        g.start("plant", plant_values(plant, graph_nodes="plant,controller", startup_timeout=20.0))
        code = g.wait_exit("plant")
        domain = lease.domain_id
    text = g.log("plant")
    assert code == 5, text
    assert f"foreign node(s) /test_probe on ROS_DOMAIN_ID {domain}" in text, text


def test_no_free_domain_is_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    with DomainLease((61, 61), port_base=TEST_PORT_BASE):  # the whole (patched) range is taken
        monkeypatch.setattr(graph, "DomainLease",
                            lambda: DomainLease((61, 61), port_base=TEST_PORT_BASE))
        code = experiment.main(["--engine", "graph", "--controllers", "pid", "--trajectories", "periodic",
                                "--duration", "0.5", "--no-progress", "--output-dir", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2
    line = _one_line(err, allowed_before=("arm-experiment: bags go to",))
    assert line.startswith("arm-experiment: no free ROS_DOMAIN_ID in 61..61"), line
    assert not list((tmp_path / "runs").glob("*/params/*.yaml"))  # nothing written


# -- start-up faults and files ----------------------------------------------------------------------

@pytest.mark.parametrize("case", ["missing", "malformed", "directory"])
def test_bad_params_file_is_one_line_exit_2(case: str, tmp_path: Path) -> None:
    path = {"missing": tmp_path / "nonexistent.yaml", "malformed": tmp_path / "bad.yaml", "directory": tmp_path}[case]
    if case == "malformed":
        path.write_text("plant:\n  ros__parameters:\n    m1: [1, 2\n")
    with DomainLease() as lease:
        result = subprocess.run(
            [sys.executable, "-m", graph.NODE_MODULES["plant"], "--ros-args", "--params-file", str(path)],
            env=lease.env(), capture_output=True, text=True, timeout=60, check=False,
        )
    assert result.returncode == 2, result.stderr
    line = _one_line(result.stderr)
    reason = {"missing": "no such file", "malformed": "not a valid ROS parameter file",
              "directory": "is a directory"}[case]
    assert f"--params-file {path}: {reason}" in line, line


@pytest.mark.parametrize("existing", ["params/pid-periodic-plant.yaml", "logs/pid-periodic-recorder.log"])
def test_graph_never_overwrites_another_runs_files(existing: str, tmp_path: Path) -> None:
    plant = load_plant(config_dir(), {"duration": 0.1, "seed": 0})
    controller = load_controller(config_dir(), "pid", {"trajectory": "periodic"})
    theirs = tmp_path / existing
    theirs.parent.mkdir(parents=True)
    theirs.write_text("another run's file\n")
    with pytest.raises(RunFailed, match=f"{theirs} exists already"):
        graph.run_graph(plant, controller, tmp_path)
    assert theirs.read_text() == "another run's file\n"
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert written == [existing]  # nothing else was written, nothing started
    assert not (tmp_path / "pid-periodic").exists()


def test_exclusive_parameter_file(tmp_path: Path) -> None:
    path = graph.write_parameter_file(tmp_path / "p.yaml", "plant", {"seed": 1}, exclusive=True)
    with pytest.raises(FileExistsError):
        graph.write_parameter_file(path, "plant", {"seed": 2}, exclusive=True)
    assert "seed: 1" in path.read_text()


def test_graph_run_names_a_foreign_node_that_joined_its_domain(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A participant that appears after the lease: the run fails naming it and the domain."""
    stack = ExitStack()
    leased: list[int] = []

    class JoinedLease(DomainLease):
        def __enter__(self) -> JoinedLease:
            super().__enter__()
            leased.append(self.domain_id)
            stack.enter_context(probe(self))  # /test_probe, in this process, joins the run's domain
            return self

    monkeypatch.setattr(graph, "DomainLease", JoinedLease)
    # The plant sees the probe's node name 0.4-3 s after its start (Fast DDS announces a participant
    # every 3 s): a run of 1 s of sim time (2 s of wall time) ended before it was seen in 1 of 5 tries.
    # 10 s of sim time outlasts that; the plant aborts when it sees the probe, so the test is no longer.
    plant = load_plant(config_dir(), {"duration": 10.0, "seed": 0})
    controller = load_controller(config_dir(), "pid", {"trajectory": "periodic"})
    with stack, pytest.raises(RunFailed) as failure:
        graph.run_graph(plant, controller, tmp_path)
    message = str(failure.value)
    assert "plant exited with status 5 (a foreign node on the run's domain)" in message, message
    assert f"foreign node(s) /test_probe on ROS_DOMAIN_ID {leased[0]}" in message, message
    assert f"foreign DDS participant(s) on ROS_DOMAIN_ID {leased[0]}: pid {os.getpid()} (" in message, message


def test_interrupt_during_the_second_run_names_the_finished_one(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    cmd = [sys.executable, "-m", "arm_controller.cli.experiment", "--engine", "graph", "--controllers", "pid,nftsmc",
           "--trajectories", "periodic", "--duration", "0.5", "--no-progress", "--output-dir", str(out)]
    second = out / "logs" / "nftsmc-periodic-plant.log"
    with _tool(cmd) as proc:
        _wait_for("second run", lambda: second.exists() and "starting the run" in second.read_text(), proc)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=10)
        _, err = proc.communicate(timeout=5)
    assert code == 143
    line = _one_line(err.decode(errors="replace"), allowed_before=("arm-experiment: bags go to",))
    assert "nftsmc-periodic interrupted by SIGTERM" in line, line
    assert line.endswith("finished 1 of 2 run(s) (pid/periodic)"), line
    status = read_status(out / "pid-periodic")
    assert status is not None and status.complete  # the finished run's bag is untouched
