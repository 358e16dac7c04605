"""arm_controller.cli.launch: a signal while a tool still imports ends it with one line."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from arm_controller.cli import launch
from arm_controller.cli.reference import TOOLS

REPO = Path(__file__).resolve().parents[3]


def _launch_module(tmp_path: Path, body: str) -> subprocess.CompletedProcess[str]:
    """Launch the tool module ``slow_tool`` (``body``) as arm-slow, in a process of its own."""
    (tmp_path / "slow_tool.py").write_text(body)
    code = "import sys; from arm_controller.cli.launch import launch; sys.exit(launch('arm-slow', 'slow_tool', []))"
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60,
                          check=False, env={"PYTHONPATH": f"{tmp_path}:{REPO}", "PATH": "/usr/bin:/bin"})


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_during_the_imports_is_one_line(tmp_path: Path, sig: signal.Signals) -> None:
    # The tool module signals its own process while it is being imported, as a Ctrl-C in the
    # half second numpy and numba take would: one line and 128 + signum, no traceback.
    done = _launch_module(tmp_path, f"import signal\nsignal.raise_signal({int(sig)})\ndef main(argv): return 0\n")
    assert done.returncode == 128 + sig, done
    assert done.stderr == f"arm-slow: interrupted by {sig.name}\n", done.stderr


def test_the_tool_runs_with_its_arguments_and_status(tmp_path: Path) -> None:
    done = _launch_module(tmp_path, "def main(argv):\n    print('argv', argv)\n    return 7\n")
    assert done.returncode == 7 and done.stdout == "argv []\n" and done.stderr == "", done


def test_every_entry_point_names_a_tool() -> None:
    # setup.py points each tool at launch.main, which finds the tool by the name it runs as.
    text = (REPO / "setup.py").read_text()
    for tool, _ in TOOLS:
        assert f'"{tool} = arm_controller.cli.launch:main"' in text, tool


def test_an_unknown_name_is_refused(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(sys, "argv", ["/usr/bin/arm-nothing"])
    assert launch.main() == 2
    err = capsys.readouterr().err
    assert "no tool named 'arm-nothing'" in err and "arm-experiment" in err
