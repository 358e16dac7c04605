"""Reading a run bag of any number of joints: the arrays are the run's, one column per joint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from bag_helpers import write_result_bag

from arm_controller.bags.read import read_run
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_controller.result import SIGNALS


def test_a_three_joint_run_reads_back_with_three_columns(tmp_path: Path) -> None:
    arm = config_dir() / "arms" / "three_link"
    result = run_inprocess(load_plant(arm, {"duration": 0.01}), load_controller(arm, "nftsmc_arbnn", {}))
    back = read_run(write_result_bag(tmp_path / "three", result))
    assert set(back.signals) == set(result.signals)
    for name in result.signals:
        assert back[name].shape == (result.steps, 3), name
        assert np.array_equal(back[name], result[name]), name
    assert set(SIGNALS) <= set(back.signals) and back.joints == 3
    assert np.array_equal(back.time, result.time)
