"""Beyond one process: two arm-tune drivers on one storage, and arm-study / arm-tune on a dask cluster.

The cluster is a ``distributed.LocalCluster`` of two worker processes; its results must
equal the local run's exactly (every RMSE and metric, every trial's parameters and value).
"""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import optuna
import pytest

from arm_controller.cli import study as study_cli
from arm_controller.paths import config_dir
from arm_controller.tuning.objectives import Design
from arm_controller.tuning.run import TuneSettings, open_study, tune

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """The address of a local dask cluster of two worker processes (closed after the module)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as local:
        yield local.scheduler_address


@pytest.mark.parametrize("storage", ["sqlite", "journal"])
def test_two_drivers_share_one_study(tmp_path: Path, storage: str) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}" if storage == "sqlite" else f"journal:{tmp_path / 'study.log'}"
    # Trials long enough (about 0.5 s each) that neither driver is done before the other has started.
    common = ["--controller", "nftsmc_tde", "--trials", "12", "--workers", "1", "--duration", "1",
              "--storage", url, "--study-name", "shared", "--max-torque-rms", "1e3", "--max-chattering", "1e7",
              "--no-progress"]
    drivers = [subprocess.Popen([sys.executable, "-m", "arm_controller.cli.tune", *common, "--out",
                                 str(tmp_path / name)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True) for name in ("a", "b")]
    try:
        outputs = [d.communicate(timeout=300) for d in drivers]
    finally:
        for d in drivers:
            if d.poll() is None:
                d.kill()
                d.wait()
    assert [d.returncode for d in drivers] == [0, 0], [e for _, e in outputs]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    from arm_controller.tuning.run import open_storage

    study = optuna.load_study(study_name="shared", storage=open_storage(url))
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert 12 <= len(done) <= 13  # each driver stops at 12; the other's last batch may cross it
    workers = {t.user_attrs["worker"] for t in done}
    assert len(workers) == 2, workers  # both processes contributed trials
    assert len({t.number for t in done}) == len(done)


def _runs_without_wall(path: Path) -> list[dict[str, Any]]:
    runs = json.loads(path.read_text())["runs"]
    for r in runs:
        r.pop("wall_s")
    return list(runs)


def test_study_on_dask_equals_local(tmp_path: Path, cluster: str) -> None:
    common = ["--seeds", "2", "--duration", "0.05", "--graph-cells", "0", "--controllers", "nftsmc_arbnn,pid"]
    assert study_cli.main([*common, "--jobs", "2", "--out", str(tmp_path / "local")]) == 0
    assert study_cli.main([*common, "--scheduler", cluster, "--out", str(tmp_path / "dask")]) == 0
    local, dask = _runs_without_wall(tmp_path / "local" / "results.json"), _runs_without_wall(
        tmp_path / "dask" / "results.json")
    assert len(local) > 20 and local == dask


def test_tune_on_dask_equals_local(tmp_path: Path, cluster: str) -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    outcome = []
    for name, scheduler in (("local", None), ("dask", cluster)):
        settings = TuneSettings(controller="nftsmc_arbnn", objective=Design(1e3, 1e7), trials=4, workers=2,
                                duration=0.05, config=config_dir(), out=tmp_path / name,
                                storage=f"sqlite:///{tmp_path / name / 'study.db'}", study_name="t",
                                scheduler=scheduler)
        study = open_study(settings)
        tune(settings, study)
        outcome.append([(t.number, t.params, t.value, t.user_attrs["runs"]) for t in study.trials])
    assert len(outcome[0]) == 4 and outcome[0] == outcome[1]


def test_unreachable_scheduler_is_one_line(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "arm_controller.cli.tune", "--trials", "1", "--duration", "0.05",
                          "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path)], check=False, cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert lines[-1].startswith("arm-tune: parameter '--scheduler': cannot reach the dask scheduler"), out.stderr


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_driver_and_leaves_no_trial_running(tmp_path: Path, signum: signal.Signals) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    # More trials than any machine finishes before the signal (20 took under 2 s with a warm
    # kernel cache): it comes once the first trial is told, with the next batch in flight.
    driver = subprocess.Popen([sys.executable, "-m", "arm_controller.cli.tune", "--controller", "nftsmc_tde",
                               "--trials", "1000", "--workers", "2", "--duration", "3", "--storage", url,
                               "--out", str(tmp_path)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True)
    try:
        assert driver.stderr is not None
        assert "up to 1000 trials" in driver.stderr.readline()  # the study is open, the first batch starts
        told = driver.stderr.readline()
        assert told.startswith("arm-tune: trial "), told
        driver.send_signal(signum)
        _, err = driver.communicate(timeout=60)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
    assert driver.returncode == 128 + signum, err
    assert err.strip().splitlines()[-1] == f"arm-tune: interrupted by {signum.name}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    states = {t.state for t in optuna.load_study(study_name="nftsmc_tde-design", storage=url).trials}
    assert optuna.trial.TrialState.RUNNING not in states and states


# ---------------------------------------------------------------- a cluster that goes away


class Cluster:
    """A dask scheduler and one worker (no nanny: a killed worker stays dead), started as
    processes on 127.0.0.1; :meth:`close` kills both by PID."""

    def __init__(self) -> None:
        with socket.socket() as s:  # a free port (the scheduler binds it a moment later)
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.address = f"tcp://127.0.0.1:{port}"
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": ROOT}
        self.scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                                           "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet)
        self.worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", self.address,
                                        "--nthreads", "1", "--no-nanny", "--no-dashboard"], **quiet)
        from distributed import Client

        with Client(self.address, timeout=60, set_as_default=False) as client:
            client.wait_for_workers(1, timeout=120)

    def close(self) -> None:
        for p in (self.worker, self.scheduler):
            if p.poll() is None:
                p.kill()
            p.wait()


@pytest.fixture
def doomed_cluster() -> Iterator[Cluster]:
    """A scheduler and worker of this test's own, for a test to kill (whatever is left dies after it)."""
    c = Cluster()
    try:
        yield c
    finally:
        c.close()


def _start(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _wait_for(proc: subprocess.Popen[str], pattern: str, timeout: float = 240) -> list[str]:
    """stderr lines of ``proc`` up to and including the first that matches ``pattern``; after
    ``timeout`` s without it, ``proc`` is killed (a read that blocks ends) and the test fails."""
    assert proc.stderr is not None
    lines: list[str] = []
    watchdog = threading.Timer(timeout, proc.kill)
    watchdog.start()
    try:
        while True:
            line = proc.stderr.readline()
            if not line:
                break
            lines.append(line)
            if re.search(pattern, line):
                return lines
    finally:
        watchdog.cancel()
    raise AssertionError(f"no line matching {pattern!r} within {timeout:g} s: {lines}")


def _finish(proc: subprocess.Popen[str], timeout: float = 120) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_study_whose_scheduler_dies_writes_what_it_has(tmp_path: Path, doomed_cluster: Cluster) -> None:
    out = tmp_path / "study"
    study = _start(["arm_controller.cli.study", "--quick", "--scheduler", doomed_cluster.address, "--out", str(out)])
    before = _wait_for(study, r"^arm-study: 5/\d+ runs")  # some runs are back
    doomed_cluster.scheduler.kill()
    stdout, stderr = _finish(study)
    err = before + stderr.splitlines(keepends=True)
    assert study.returncode == 1, err
    assert "Traceback" not in "".join(err), err
    last = err[-1].strip()
    match = re.fullmatch(rf"arm-study: lost the dask scheduler at {doomed_cluster.address}; (\d+) of (\d+) runs "
                         rf"finished, written to {re.escape(str(out))} marked incomplete", last)
    assert match, last
    data = json.loads((out / "results.json").read_text())
    assert len(data["runs"]) == int(match.group(1)) >= 5 and int(match.group(2)) > len(data["runs"])
    assert data["incomplete"].startswith(f"lost the dask scheduler at {doomed_cluster.address}")
    assert all(r["error"] is None and r["steps"] > 0 for r in data["runs"])
    assert "**Incomplete: lost the dask scheduler" in (out / "results.md").read_text()
    assert str(out / "results.json") in stdout.splitlines()


def test_study_whose_only_worker_dies_gives_up_after_the_timeout(tmp_path: Path, doomed_cluster: Cluster) -> None:
    out = tmp_path / "study"
    study = _start(["arm_controller.cli.study", "--quick", "--scheduler", doomed_cluster.address, "--out", str(out),
                    "--worker-timeout", "3"])
    before = _wait_for(study, r"^arm-study: 5/\d+ runs")
    doomed_cluster.worker.kill()
    lines = _wait_for(study, "has no workers", timeout=60)
    assert lines[-1].strip() == (f"arm-study: the dask cluster at {doomed_cluster.address} has no workers; waiting "
                                 "up to 3 s (--worker-timeout)"), before + lines
    alone = time.monotonic()
    _, stderr = _finish(study)
    waited = time.monotonic() - alone
    assert study.returncode == 1, stderr
    assert re.fullmatch(rf"arm-study: the dask cluster at {doomed_cluster.address} has had no workers for 3 s "
                        r"\(--worker-timeout\); \d+ of \d+ runs finished, written to .* marked incomplete",
                        stderr.strip().splitlines()[-1]), stderr
    assert waited < 60, waited  # bounded: the timeout, then the report
    assert json.loads((out / "results.json").read_text())["incomplete"]


def test_tune_whose_scheduler_dies_keeps_every_finished_trial(tmp_path: Path, doomed_cluster: Cluster) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    driver = _start(["arm_controller.cli.tune", "--controller", "nftsmc_tde", "--trials", "40", "--workers", "2",
                     "--duration", "0.5", "--storage", url, "--study-name", "s", "--out", str(tmp_path),
                     "--scheduler", doomed_cluster.address])
    _wait_for(driver, r"^arm-tune: trial \d+ .*; 2/40 ")  # a batch told
    doomed_cluster.scheduler.kill()
    _, stderr = _finish(driver)
    assert driver.returncode == 1, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == (f"arm-tune: lost the dask scheduler at {doomed_cluster.address}; the "
                                               "finished trials are kept in the study (run again to resume)")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    trials = optuna.load_study(study_name="s", storage=url).trials
    states = [t.state for t in trials]
    assert optuna.trial.TrialState.RUNNING not in states
    assert states.count(optuna.trial.TrialState.COMPLETE) >= 2
    assert all(t.user_attrs.get("runs") for t in trials if t.state == optuna.trial.TrialState.COMPLETE)


def test_tune_whose_only_worker_dies_gives_up_after_the_timeout(tmp_path: Path, doomed_cluster: Cluster) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    driver = _start(["arm_controller.cli.tune", "--controller", "nftsmc_tde", "--trials", "40", "--workers", "2",
                     "--duration", "0.5", "--storage", url, "--study-name", "s", "--out", str(tmp_path),
                     "--scheduler", doomed_cluster.address, "--worker-timeout", "3"])
    _wait_for(driver, r"^arm-tune: trial \d+ .*; 2/40 ")  # a batch told
    doomed_cluster.worker.kill()
    lines = _wait_for(driver, "has no workers", timeout=60)
    assert lines[-1].strip() == (f"arm-tune: the dask cluster at {doomed_cluster.address} has no workers; waiting "
                                 "up to 3 s (--worker-timeout)"), lines
    alone = time.monotonic()
    _, stderr = _finish(driver)
    waited = time.monotonic() - alone
    assert driver.returncode == 1, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == (f"arm-tune: the dask cluster at {doomed_cluster.address} has had no "
                                               "workers for 3 s (--worker-timeout); the finished trials are kept in "
                                               "the study (run again to resume)")
    assert waited < 60, waited  # bounded: the timeout, then the report
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    states = [t.state for t in optuna.load_study(study_name="s", storage=url).trials]
    assert optuna.trial.TrialState.RUNNING not in states  # the batch in flight is failed, not left running
    assert states.count(optuna.trial.TrialState.COMPLETE) >= 2
