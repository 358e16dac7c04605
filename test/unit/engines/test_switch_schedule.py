"""The switching schedule and the report of a switching run (arm_controller.engines.switching), without ROS."""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.engines.switching import Switch, node_name, parse_switch, switch_report
from arm_sim.params import ConfigError

LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")


def test_a_schedule_is_laws_from_times() -> None:
    assert parse_switch("pid:0, nftsmc_arbnn:3.0,pid:5", LAWS) == (
        Switch("pid", 0.0), Switch("nftsmc_arbnn", 3.0), Switch("pid", 5.0))
    assert node_name("pid") == "controller_pid"


@pytest.mark.parametrize(("text", "why"), [
    ("pid:0", "at least one switch"),
    ("pid:1,nftsmc:2", "a first law at 0"),
    ("pid:0,bogus:1", "unknown law 'bogus'"),
    ("pid:0,nftsmc:x", "expected LAW:TIME"),
    ("pid:0,nftsmc", "expected LAW:TIME"),
    ("pid:0,nftsmc:2,nftsmc_tde:1", "must increase"),
    ("pid:0,pid:1", "already commands"),
    ("pid:0,nftsmc:inf", "expected LAW:TIME"),
])
def test_a_bad_schedule_is_one_line_naming_the_option(text: str, why: str) -> None:
    with pytest.raises(ConfigError, match="--switch") as info:
        parse_switch(text, LAWS)
    assert why in str(info.value) and "\n" not in str(info.value)


def test_the_report_finds_each_change_and_its_jump() -> None:
    laws = ["pid"] * 5 + ["nftsmc"] * 3
    effort = np.array([[k * 0.1, 0.0] for k in range(8)])
    effort[5] = [2.0, -1.0]
    (r,) = switch_report(laws, np.arange(8, dtype=np.int64) * 100_000, effort)
    assert (r.step, r.before, r.after) == (5, "pid", "nftsmc")
    assert r.time_s == pytest.approx(5e-4)
    assert r.jump == pytest.approx((1.6, 1.0)) and r.typical == pytest.approx(0.1)
