"""The batch engine's progress and stopping (arm_controller/engines/batch.py, progress.py).

While a chunk runs, the caller's thread polls it: ``progress`` gets runs and steps done,
and a signal stops every run within milliseconds; the runs that ended are handed back
exactly as an uninterrupted call gives them, and a run cut short never is. The command
line shows it: a progress line on stderr, and Ctrl-C ends ``--engine batch`` within a
second with one line and exit 130.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from typing import Any

import pytest

from arm_controller.engines.batch import BatchInterrupted, Job, limited_threads, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.paths import config_dir
from arm_controller.progress import BatchProgress
from arm_controller.signals import signals_raise

CONFIG = config_dir()


def _job(controller: str, duration: float, seed: int = 0) -> Job:
    return Job(load_plant(CONFIG, {"duration": duration, "seed": seed}),
               load_controller(CONFIG, controller, {"trajectory": "periodic"}))


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_batch_progress_redraws_on_a_terminal_and_ends_with_one_line() -> None:
    stream = _Terminal()
    shown = BatchProgress(160, 16_000_000, stream=stream, delay=0.0)
    shown.update(37, 4_000_000)
    drawn = stream.getvalue()
    assert drawn.startswith("\r\033[Kbatch [#######") and " 37/160 runs, " in drawn, drawn
    assert " steps/s, " in drawn and drawn.endswith(" s left"), drawn
    shown.update(160, 16_000_000)
    shown.close()
    last = stream.getvalue().rsplit("\r\033[K", 1)[1]
    assert last.startswith("batch: 160 of 160 runs, 16,000,000 steps in ") and last.endswith(" steps/s)\n"), last
    # Elsewhere (a pipe, a CI log) nothing until the one line at the end.
    piped = io.StringIO()
    quiet = BatchProgress(2, 200, stream=piped, delay=0.0)
    quiet.update(1, 100)
    assert piped.getvalue() == ""
    quiet.update(2, 200)
    quiet.close()
    assert piped.getvalue().startswith("batch: 2 of 2 runs, 200 steps in ")


def test_progress_follows_the_runs_and_ends_at_the_total() -> None:
    jobs = [_job("pid", 0.3, seed) for seed in range(3)] + [_job("nftsmc", 0.2)]
    seen: list[tuple[int, int]] = []
    outcomes = list(run_batch(jobs, chunk=2, progress=lambda runs, steps: seen.append((runs, steps))))
    assert all(o.scores is not None for o in outcomes)
    assert seen[-1] == (4, 3 * 3000 + 2000), seen
    assert all(a[0] <= b[0] and a[1] <= b[1] for a, b in itertools.pairwise(seen)), seen
    assert all(0 <= runs <= 4 for runs, _ in seen)


def test_a_signal_stops_the_chunk_at_once_and_keeps_only_the_runs_that_ended() -> None:
    # One chunk (runs of one length): the PID runs' group completes, then the slow law's
    # runs (0.2 s or more each on one core) are cut short.
    steps = 200_000
    fast = [_job("pid", steps * 1e-4, seed) for seed in range(2)]
    slow = [_job("nftsmc_arbnn", steps * 1e-4, seed) for seed in range(2)]
    sent: dict[str, float] = {}

    def progress(runs: int, done: int) -> None:
        if runs == 2 and done > 2 * steps and not sent:  # the slow runs are under way
            sent["at"] = time.perf_counter()
            os.kill(os.getpid(), signal.SIGINT)

    with limited_threads(1), signals_raise(), pytest.raises(BatchInterrupted) as caught:
        list(run_batch(fast + slow, progress=progress))
    stopped_after = time.perf_counter() - sent["at"]
    assert stopped_after < 1.0, stopped_after
    exc = caught.value
    assert exc.exit_code == 130 and exc.name == "SIGINT"
    assert [o.job for o in exc.finished] == fast and exc.stopped == slow
    # What ended is what an uninterrupted call gives, bit for bit.
    for got, expected in zip(exc.finished, run_batch(fast), strict=True):
        assert got.steps == expected.steps == steps and got.scores == expected.scores


def _pty_run(args: list[str], wait_for: bytes, timeout: float = 120.0) -> dict[str, Any]:
    """``arm-experiment ARGS`` with stderr on a terminal: SIGINT once ``wait_for`` is drawn."""
    primary, secondary = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "arm_controller.cli.experiment", *args],
                            stdout=subprocess.PIPE, stderr=secondary, stdin=subprocess.DEVNULL)
    os.close(secondary)
    seen = b""
    sent = line = None
    mark = 0
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ready, _, _ = select.select([primary], [], [], 0.1)
            if ready:
                try:
                    chunk = os.read(primary, 4096)
                except OSError:  # the process closed the terminal
                    break
                if not chunk:
                    break
                seen += chunk
            if sent is not None and line is None and b"interrupted" in seen[mark:]:
                line = time.monotonic() - sent
            if sent is None and wait_for in seen:
                proc.send_signal(signal.SIGINT)
                sent, mark = time.monotonic(), len(seen)
            if proc.poll() is not None and not ready:
                break
        code = proc.wait(timeout=10)
        ended = time.monotonic()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(primary)
    assert proc.stdout is not None
    return {"code": code, "stderr": seen.decode(errors="replace"), "stdout": proc.stdout.read().decode(),
            "after": None if sent is None else ended - sent, "line": line}


@pytest.mark.slow
def test_ctrl_c_ends_the_batch_command_within_a_second_with_one_line() -> None:
    # 64 runs of 10 s: one chunk of 6.4e6 steps of the slowest law, seconds on two cores.
    # The bar is drawn once the command has run 1 s, within the chunk: the signal lands there.
    run = _pty_run(["--engine", "batch", "--controllers", "nftsmc_arbnn", "--trajectories", "periodic",
                    "--seeds", "0-63", "--duration", "10", "--format", "json"], wait_for=b"/64 runs, ")
    assert run["after"] is not None, run["stderr"]
    assert run["code"] == 130, run
    assert run["line"] < 1.0, run  # the line, once every run has stopped
    assert run["after"] < 2.0, run  # the process is gone: interpreter exit included
    assert run["stdout"] == ""  # no JSON, no table: nothing cut short passes for a result
    text = run["stderr"].replace("\033[K", "").replace("\r", "\n")
    last = [x for x in text.split("\n") if x.strip()][-1]
    assert last.startswith("arm-experiment: batch interrupted by SIGINT after "), run["stderr"]
    finished = int(last.split("; finished ")[1].split(" of ")[0])
    assert 0 <= finished < 64 and last.endswith(f"the {64 - finished} others stopped unfinished (not scored)")
    assert "Traceback" not in run["stderr"]
    # The progress line drawn before: runs done of total, steps/s, time left.
    assert " [" in run["stderr"] and "/64 runs, " in run["stderr"] and " s left" in run["stderr"], run["stderr"]


def test_the_batch_command_prints_its_progress_line_and_no_progress_none() -> None:
    common = [sys.executable, "-m", "arm_controller.cli.experiment", "--engine", "batch", "--controllers", "pid",
              "--trajectories", "periodic", "--seeds", "0-2", "--duration", "0.1", "--format", "json"]
    shown = subprocess.run(common, capture_output=True, text=True, timeout=120, check=False)
    assert shown.returncode == 0, shown.stderr
    (line,) = shown.stderr.splitlines()  # not a terminal: the one line at the end
    assert line.startswith("batch: 3 of 3 runs, 3,000 steps in ") and line.endswith(" steps/s)"), line
    quiet = subprocess.run([*common, "--no-progress"], capture_output=True, text=True, timeout=120, check=False)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr
    rmse = [[r["rmse"] for r in json.loads(p.stdout)["runs"]] for p in (shown, quiet)]
    assert rmse[0] == rmse[1] and len(rmse[0]) == 3
