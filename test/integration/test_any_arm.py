"""The graph and the composed engines on another arm: the three-link toy arm, every law, bitwise as in process.

``config/arms/three_link/`` (docs/arms.md): the plant node simulates the model's URDF (its
``model_urdf``) on three joints, the controller node runs the law on them, the recorder
writes three-joint messages and the arm's /tf. Each run is compared with the in-process
engine sample by sample, to the bit (every signal, three columns each, and the NN weight
norm), and its bag scores to the in-process RMSE of every joint. The composed engine runs
1 s of simulated time (the very node code, in one process); the multi-process graph,
whose difference is only the processes between the nodes, 0.3 s (CI's budget). Every
run takes a ROS domain of its own (run_graph's DomainLease). Each graph bag is also replayed
(arm-replay's engine): by its own law to identical commands on every joint, and by another
law only with that arm's parameter file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.score import score_bag
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.engines.replay import replay
from arm_controller.paths import config_dir
from arm_controller.wire import JOINT_STATES, TF
from arm_sim.params import ConfigError

ARM = config_dir() / "arms" / "three_link"
PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")
DURATION = {"composed": 1.0, "graph": 0.3}  # s of simulated time (10,000 and 3,000 lockstep steps)
JOINTS = ("joint1", "joint2", "joint3")


@pytest.mark.parametrize("engine", ["composed", "graph"])
@pytest.mark.parametrize("law", PAPER_LAWS)
def test_three_joints_through_the_graph_are_bitwise_the_in_process_run(law: str, engine: str,
                                                                       tmp_path: Path) -> None:
    plant = load_plant(ARM, {"duration": DURATION[engine], "seed": 3})
    control = load_controller(ARM, law, {"trajectory": "periodic"})
    assert plant.joints == control.joints == 3
    local = run_inprocess(plant, control)
    result, bag = run_graph(plant, control, tmp_path, composed=engine == "composed")
    assert result.engine == engine and result.steps == local.steps == plant.steps
    assert np.array_equal(result.time, local.time)
    assert set(result.signals) == set(local.signals)
    for name, values in local.signals.items():
        assert result.signals[name].shape == values.shape == (plant.steps, 3), name
        assert np.array_equal(result.signals[name].view(np.int64), values.view(np.int64)), f"{law}: {name} differs"
    assert np.array_equal(result.nn_weight_norm.view(np.int64), local.nn_weight_norm.view(np.int64))
    assert (local.nn_weight_norm.max() > 0) == (law == "nftsmc_arbnn")
    summary, note = score_bag(bag)
    assert note is None and summary.trajectory == "periodic"  # matched on the bag's three joints
    assert summary.scores == score_run(local) and len(summary.scores.position) == 3
    # The bag is the arm's: three-joint states, and /tf with a transform per URDF joint.
    with AnyReader([bag]) as reader:
        states = [c for c in reader.connections if c.topic == JOINT_STATES]
        first = next(reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=states))
        tfs = [c for c in reader.connections if c.topic == TF]
        frames = next(reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=tfs))
    assert tuple(first.name) == JOINTS and len(first.position) == len(first.effort) == 3
    assert {"link1", "link2", "link3"} <= {t.child_frame_id for t in frames.transforms}
    if engine == "graph":  # arm-replay of the three-joint bag: the run's own law and parameters, every joint
        report = replay(bag, law)
        assert report.compared == report.identical == plant.steps and len(report.differences) == 3
        other = "pid" if law != "pid" else "nftsmc"
        with pytest.raises(ConfigError, match=rf"config/{other}.yaml: parameter 'joint_names': got \['joint1', "
                                              r"'joint2'\]; the arm of .* has the joints \['joint1', 'joint2', "
                                              r"'joint3'\]"):
            replay(bag, other)  # the package's law file is the paper's arm's
        assert replay(bag, other, tmp_path / "other", ARM / f"{other}.yaml").replayed == plant.steps


UR5E = config_dir() / "arms" / "ur5e"
UR5E_RUNS = [("composed", law, 0.2) for law in PAPER_LAWS] + [("graph", "nftsmc_arbnn", 0.1)]


@pytest.mark.parametrize(("engine", "law", "duration"), UR5E_RUNS)
def test_the_ur5e_through_the_graph_is_bitwise_the_in_process_run(engine: str, law: str, duration: float,
                                                                  tmp_path: Path) -> None:
    """The 6-DOF arm with the gains arm-tune found (config/arms/ur5e/): every law composed, the proposed
    one through the multi-process graph too (short runs: CI's budget; test_ur5e.py runs 1 s in process
    and batch, and bounds the tracking error)."""
    plant = load_plant(UR5E, {"duration": duration})
    control = load_controller(UR5E, law, {"trajectory": "aperiodic"})
    assert plant.joints == control.joints == 6
    local = run_inprocess(plant, control)
    result, bag = run_graph(plant, control, tmp_path, composed=engine == "composed")
    assert result.engine == engine and result.steps == local.steps == plant.steps
    for name, values in local.signals.items():
        assert result.signals[name].shape == values.shape == (plant.steps, 6), name
        assert np.array_equal(result.signals[name].view(np.int64), values.view(np.int64)), f"{law}: {name} differs"
    assert np.array_equal(result.nn_weight_norm.view(np.int64), local.nn_weight_norm.view(np.int64))
    summary, note = score_bag(bag)
    assert note is None and summary.trajectory == "aperiodic" and summary.scores == score_run(local)
    with AnyReader([bag]) as reader:
        tfs = [c for c in reader.connections if c.topic == TF]
        frames = next(reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=tfs))
    assert {"shoulder_link", "wrist_3_link"} <= {t.child_frame_id for t in frames.transforms}
