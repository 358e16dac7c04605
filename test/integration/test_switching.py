"""Switching laws while the arm moves: two controller nodes on one lockstep plant, the switcher in between.

PID commands from t = 0, the proposed law (NFTSMC+TDE+ARBNN) from t = 0.3 s; both run
in hot standby, so the take-over is bumpless. A cold take-over (the new law started
afresh) jumps by about 2.8 N m at this instant (test/unit/core/test_control_loop.py); the
bound here is 0.05 N m (measured: about 0.011 N m, some 3 times the largest one-step
change of the commands in the 10 ms before).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from arm_controller.bags.runstatus import read_status
from arm_controller.controllers import registry
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_switching
from arm_controller.engines.switching import parse_switch, read_switch_run
from arm_controller.paths import config_dir

SCHEDULE = "pid:0,nftsmc_arbnn:0.3"
DURATION = 0.6  # s: 6000 lockstep steps
JUMP_BOUND = 0.05  # N m


def test_a_switch_through_the_graph_is_bumpless_and_every_step_has_one_law(tmp_path: Path) -> None:
    switches = parse_switch(SCHEDULE, registry.controller_types())
    plant = load_plant(config_dir(), {"duration": DURATION})
    controllers = [load_controller(config_dir(), law, {"trajectory": "periodic"}) for law in ("pid", "nftsmc_arbnn")]
    bag = run_switching(plant, controllers, switches, tmp_path)
    status = read_status(bag)
    assert status is not None and status.complete
    run = read_switch_run(bag)
    assert len(run.laws) == plant.steps
    assert list(run.stamps) == [k * plant.dt_ns for k in range(plant.steps)]  # every step answered, once
    (report,) = run.reports()
    k = report.step
    assert (report.before, report.after) == ("pid", "nftsmc_arbnn")
    assert set(run.laws[:k]) == {"pid"} and set(run.laws[k:]) == {"nftsmc_arbnn"}
    # It takes effect once the states reach 0.3 s and the lifecycle calls are through.
    assert 0.3 <= report.time_s < 0.35, report
    assert max(report.jump) <= JUMP_BOUND, report
    plant_log = (tmp_path / "logs" / f"{bag.name}-plant.log").read_text()
    assert "0 command(s) refused" in plant_log


def test_a_bad_switch_exits_2_in_one_line() -> None:
    proc = subprocess.run([sys.executable, "-m", "arm_controller.cli.experiment", "--switch", "pid:0,bogus:1"],
                          check=False, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown law 'bogus'" in proc.stderr
