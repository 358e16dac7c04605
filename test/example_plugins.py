"""Installing an example plugin package (examples/<name>) into the venv for a test module.

A copy is pip-installed (no network, no build isolation, no dependencies) so that the
source tree stays clean, and it is uninstalled afterwards whatever happens.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from arm_controller.controllers import registry

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
TIMEOUT = 180.0


def pip(*args: str) -> None:
    """``python -m pip ARGS``; it must succeed."""
    proc = subprocess.run([sys.executable, "-m", "pip", *args], capture_output=True, text=True, timeout=TIMEOUT,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def run(*cmd: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess[str]:
    """``cmd``; it must exit 0 (its output is in the assertion message otherwise)."""
    proc = subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


@contextmanager
def installed_example(name: str, distribution: str, where: Path) -> Iterator[Path]:
    """``examples/<name>`` copied under ``where`` and installed; yields the copy; always uninstalled."""
    src = where / name
    shutil.copytree(REPO / "examples" / name, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    try:
        pip("install", "-q", "--no-deps", "--no-build-isolation", "--no-index", str(src))
        registry.refresh()
        yield src
    finally:
        pip("uninstall", "-y", "-q", distribution)
        registry.refresh()
