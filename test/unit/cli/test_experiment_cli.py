"""arm-experiment end to end (in-process engine), bad input, divergence, and the paper's PID row.

The CLI is run as a subprocess (``python -m arm_controller.cli.experiment``), exactly as users
run it, so exit codes, stdout and stderr are the real ones. ``--engine inprocess`` is always
passed explicitly: the default engine may change.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.paper import paper_rmse
from arm_controller.controllers.config import PIDConfig
from arm_controller.controllers.registry import controller_types
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.paths import config_dir
from arm_sim.plant import PlantConfig

RUN_KEYS = {"controller", "trajectory", "engine", "seed", "duration_s", "steps", "rmse", "wall_s"}


def cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arm_controller.cli.experiment", "--engine", "inprocess", *args],
        capture_output=True, text=True, timeout=timeout, check=False,
    )


@pytest.fixture(scope="module")
def json_run():
    proc = cli("--format", "json", "--duration", "0.05", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_json_contract(json_run):
    assert set(json_run) == {"runs"}
    runs = json_run["runs"]
    assert len(runs) == 8
    pairs = {(r["controller"], r["trajectory"]) for r in runs}
    assert pairs == {(c, t) for c in controller_types() for t in ("periodic", "aperiodic")}
    for r in runs:
        assert set(r) == RUN_KEYS
        assert set(r["rmse"]) == {"position", "velocity"}
        for key in ("position", "velocity"):
            assert len(r["rmse"][key]) == 2
            assert all(isinstance(x, float) and np.isfinite(x) and x >= 0 for x in r["rmse"][key])
        assert r["engine"] == "inprocess"
        assert r["seed"] == 0
        assert r["duration_s"] == 0.05
        assert r["steps"] == 500  # 0.05 s / 1e-4 s
        assert isinstance(r["wall_s"], float) and r["wall_s"] >= 0


def test_json_rmse_is_the_engine_rmse(json_run):
    """The CLI reports what the engine computes for the shipped config (no re-scaling)."""
    d = config_dir()
    plant = load_plant(d, {"duration": 0.05})
    for r in json_run["runs"]:
        if r["controller"] not in ("pid", "nftsmc_arbnn"):
            continue
        result = run_inprocess(plant, load_controller(d, r["controller"], {"trajectory": r["trajectory"]}))
        scores = score_run(result)
        # Independently of score(): the position RMSE straight from the recorded arrays.
        err = result["position"] - result["reference_position"]
        np.testing.assert_allclose(r["rmse"]["position"], np.sqrt(np.mean(err**2, axis=0)), rtol=1e-12)
        np.testing.assert_allclose(r["rmse"]["velocity"], scores.velocity, rtol=1e-12)


def test_seed_changes_the_disturbance_only():
    a = json.loads(cli("--format", "json", "--duration", "0.05", "--no-progress", "--controllers", "pid",
                       "--trajectories", "periodic", "--seed", "3").stdout)["runs"][0]
    b = json.loads(cli("--format", "json", "--duration", "0.05", "--no-progress", "--controllers", "pid",
                       "--trajectories", "periodic", "--seed", "3").stdout)["runs"][0]
    c = json.loads(cli("--format", "json", "--duration", "0.05", "--no-progress", "--controllers", "pid",
                       "--trajectories", "periodic", "--seed", "4").stdout)["runs"][0]
    assert a["seed"] == 3 and c["seed"] == 4
    assert a["rmse"] == b["rmse"]  # reproducible
    assert a["rmse"] != c["rmse"]  # and the seed matters
    assert a["rmse"]["position"] == pytest.approx(c["rmse"]["position"], rel=0.05)  # but only a little


def test_table_output():
    proc = cli("--duration", "0.05", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "Table 2" in out and "Table 3" in out
    assert out.index("Table 2") < out.index("Table 3")
    for label in ("PID", "NFTSMC", "NFTSMC+TDE", "Proposed"):
        assert re.search(rf"^{re.escape(label)}\s+\|", out, re.MULTILINE), label
    # Each cell is "ours paper ratio"; the ratio must be ours / paper.
    pid_row = next(line for line in out.splitlines() if line.startswith("PID"))
    cells = [c.split() for c in pid_row.split("|")[1:]]
    assert len(cells) == 4
    for ours, paper, ratio in cells:
        assert float(ratio) == pytest.approx(float(ours) / float(paper), abs=0.006)
    # The paper's PID periodic J1 position is 282e-4 rad: the table shows it in 1e-4 units.
    assert float(cells[0][1]) == pytest.approx(282.0)


def test_several_seeds_print_one_pair_of_tables_and_per_seed_one_pair_each():
    common = ("--duration", "0.05", "--no-progress", "--controllers", "pid,nftsmc", "--seeds", "0-2")
    summary = cli(*common)
    assert summary.returncode == 0, summary.stderr
    out = summary.stdout
    assert out.count("Table 2") == out.count("Table 3") == 1 and "3 seeds 0-2" in out
    ours, pm, spread, _paper, _ratio = next(line for line in out.splitlines()
                                            if line.startswith("PID")).split("|")[1].split()
    runs = json.loads(cli(*common, "--format", "json").stdout)["runs"]  # the JSON lists every run, as before
    assert len(runs) == 12
    values = [r["rmse"]["position"][0] / 1e-4 for r in runs if (r["controller"], r["trajectory"]) ==
              ("pid", "periodic")]
    assert pm == "±" and float(ours) == pytest.approx(np.mean(values), abs=6e-4) and float(spread) > 0
    each = cli(*common, "--per-seed").stdout
    assert each.count("Table 2") == 3 and "seed 2," in each


BAD_INPUTS = [
    (["--controllers", "lqr"], ["--controllers", "'lqr'", "pid", "nftsmc_arbnn"]),
    (["--trajectories", "circle"], ["--trajectories", "'circle'", "periodic", "aperiodic"]),
    (["--set", "plant.m1=-1"], ["'m1'", "-1", "(0, inf)"]),
    (["--set", "plant.dt=0"], ["'dt'", "[1e-06, 0.01]"]),
    (["--set", "nftsmc.alpha=1.1"], ["'alpha'", "1.1", "alpha > p/l"]),
    (["--set", "nftsmc.p=8"], ["'p'", "8", "odd"]),
    (["--set", "plant.nosuch=1"], ["'nosuch'", "unknown parameter", "m1"]),
    (["--set", "nonsense"], ["--set", "TARGET.KEY=VALUE"]),
    (["--set", "pid.kp=[1, oops"], ["--set", "YAML"]),
    (["--format", "xml"], ["--format", "'xml'", "table", "json"]),
    (["--duration", "-1"], ["--duration", "-1", "> 0"]),
    (["--duration", "0"], ["--duration", "> 0"]),
    (["--seed", "-2"], ["--seed", "-2"]),
    (["--engine", "graph", "--namespace", "/arm/1st"], ["--namespace", "'/arm/1st'", "/cell1/arm"]),
    (["--engine", "graph", "--namespace", "arm//x"], ["--namespace", "'arm//x'"]),
    (["--namespace", "/arm"], ["--namespace", "inprocess engine", "graph or composed"]),
    (["--per-seed"], ["--per-seed", "without --seeds"]),
]


@pytest.mark.parametrize(("args", "fragments"), BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_bad_input_exits_2_with_one_line(args, fragments):
    proc = cli(*args, "--duration", "0.01") if "--duration" not in args else cli(*args)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("arm-experiment: ")
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert proc.stdout == ""  # nothing ran


# --- runs that diverge -------------------------------------------------------------------


def _failure_time(message: str) -> float:
    match = re.search(r"at t = ([0-9.]+) s", message)
    assert match, message
    return float(match.group(1))


@pytest.mark.parametrize("kp", [1e12, 1e50])  # 1e50: an RK4 stage overflows to inf
def test_engine_raises_run_failed_naming_time_and_controller(kp):
    plant = PlantConfig(duration=0.5)
    controller = PIDConfig(kp=(kp, kp), trajectory="aperiodic")
    with pytest.raises(RunFailed) as info:
        run_inprocess(plant, controller)
    message = str(info.value)
    assert "pid" in message and "aperiodic" in message
    t_fail = _failure_time(message)
    assert 0.0 < t_fail < 0.5
    # The reported time is the first step whose result is non-finite: a run that stops
    # one step earlier completes, with a finite state throughout.
    steps_ok = round(t_fail / plant.dt) - 1
    if steps_ok > 0:
        ok = run_inprocess(PlantConfig(duration=steps_ok * plant.dt), controller)
        assert ok.steps == steps_ok
        assert np.all(np.isfinite(ok["position"]))
    with pytest.raises(RunFailed):
        run_inprocess(PlantConfig(duration=(steps_ok + 1) * plant.dt), controller)


def test_cli_reports_a_diverging_run_and_continues():
    proc = cli("--format", "json", "--duration", "0.05", "--no-progress", "--controllers", "pid,nftsmc",
               "--trajectories", "periodic", "--set", "pid.kp=[1.0e+50, 1.0e+50]")
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("arm-experiment: run failed: pid on periodic")
    assert 0.0 < _failure_time(lines[0]) <= 0.05
    runs = json.loads(proc.stdout)["runs"]
    assert [r["controller"] for r in runs] == ["nftsmc"]  # the healthy run still reported


# --- the paper's PID row (Tables 2 and 3) ------------------------------------------------


@pytest.mark.parametrize("trajectory", ["periodic", "aperiodic"])
def test_full_pid_run_reproduces_the_paper_row(trajectory):
    """PID is the one law the paper specifies completely, so its row is the check that the
    plant, disturbances, measurement and metrics match the paper: every cell within 30 %."""
    d = config_dir()
    plant = load_plant(d, {})
    assert plant.duration == 10.0
    result = run_inprocess(plant, load_controller(d, "pid", {"trajectory": trajectory}), record_weights=False)
    assert result.steps == 100_000
    ours = score_run(result)
    paper = paper_rmse(trajectory, "pid")
    assert paper is not None
    for kind in ("position", "velocity"):
        for j in range(2):
            ratio = getattr(ours, kind)[j] / paper[kind][j]
            assert 0.7 <= ratio <= 1.3, (trajectory, kind, j, ratio)
