"""What the ROS 2 command-line tools would do, for the packaging tests (ros2cli is not on PyPI).

``ros2 run PKG EXE`` looks up ``get_package_prefix(PKG)`` with ament_index_python and execs
``<prefix>/lib/PKG/EXE``; :func:`start_and_interrupt` then does what Ctrl-C does.
"""

from __future__ import annotations

import ast
import os
import subprocess
import time
from pathlib import Path

import pytest

from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.processes import ManagedProcess

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "arm_controller"
NODE_TIMEOUT = 60.0
READY_LINE = "controller 'nftsmc_arbnn' ready"


def setup_py_entry_points(variable: str) -> list[str]:
    """The console_scripts names listed in setup.py's ``variable`` (setup.py is not run)."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == variable for t in node.targets):
            return [spec.split("=", 1)[0].strip() for spec in ast.literal_eval(node.value)]
    raise AssertionError(f"setup.py defines no {variable}")


def run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess[str]:
    """Run ``cmd`` to completion (stdout and stderr together), failing the test on a timeout."""
    with ManagedProcess(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT) as proc:
        try:
            out, _ = proc.popen.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{' '.join(cmd)} did not finish within {timeout:g} s")
        return subprocess.CompletedProcess(cmd, proc.popen.returncode, out.decode(errors="replace"))


def start_and_interrupt(executable: Path, env: dict[str, str], log: Path, maps: list[str] | None = None) -> str:
    """Exec the node, wait for its ready line, SIGINT it; return its log (exit status 0 asserted).

    ``maps``, when given, receives the files the running node had mapped (/proc/PID/maps):
    which shared libraries it loaded.
    """
    assert os.access(executable, os.X_OK), executable
    with DomainLease() as lease, ManagedProcess([str(executable)], env=lease.env(env), stdout=log, stderr=log) as proc:
        deadline = time.monotonic() + NODE_TIMEOUT
        while READY_LINE not in log.read_text(errors="replace"):
            assert proc.running(), f"{executable} exited with {proc.returncode}: {log.read_text(errors='replace')}"
            assert time.monotonic() < deadline, f"no ready line from {executable}: {log.read_text(errors='replace')}"
            time.sleep(0.05)
        if maps is not None:
            lines = Path(f"/proc/{proc.popen.pid}/maps").read_text().splitlines()
            maps.extend(sorted({line.split(maxsplit=5)[5] for line in lines if len(line.split(maxsplit=5)) == 6}))
        code = proc.stop()  # SIGINT first, as Ctrl-C in `ros2 run`
    text = log.read_text(errors="replace")
    assert code == 0, f"{executable} exited with {code} on SIGINT: {text}"
    assert "Traceback" not in text, text
    return text
