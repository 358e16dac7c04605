"""Beyond one process: two arm-tune drivers on one storage, and arm-study / arm-tune on a dask cluster.

The cluster is a ``distributed.LocalCluster`` of two worker processes; its results must
equal the local run's exactly (every RMSE and metric, every trial's parameters and value).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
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
    driver = subprocess.Popen([sys.executable, "-m", "arm_controller.cli.tune", "--controller", "nftsmc_tde",
                               "--trials", "20", "--workers", "2", "--duration", "3", "--storage", url,
                               "--out", str(tmp_path)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True)
    try:
        assert driver.stderr is not None
        assert "up to 20 trials" in driver.stderr.readline()  # the study is open, the first batch starts
        time.sleep(2.0)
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
