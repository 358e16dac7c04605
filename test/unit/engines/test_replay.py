"""arm-replay: a graph-recorded bag replayed through a controller, open loop.

The identity: replaying a bag with the controller (and parameters) that produced it gives
bitwise the same commands and the same /controller_state. One short graph run (0.1 s,
1000 steps) is the recorded data for every test here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from arm_controller.bags.read import read_run
from arm_controller.cli import replay as replay_cli
from arm_controller.engines import replay
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.paths import config_dir

DURATION = 0.1
STEPS = 1000


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from arm_controller.engines.graph import run_graph

    directory = config_dir()
    plant = load_plant(directory, {"duration": DURATION, "seed": 3})
    controller = load_controller(directory, "nftsmc_arbnn", {"trajectory": "aperiodic"})
    result, bag = run_graph(plant, controller, tmp_path_factory.mktemp("runs") / "run")
    assert result.steps == STEPS
    return bag


def _topic_raw(bag: Path, topic: str) -> list[tuple[int, bytes]]:
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [(t, bytes(raw)) for _, t, raw in reader.messages(connections=conns)] if conns else []


def test_replay_with_the_recording_controller_is_identical(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "same"
    report = replay.replay(recorded, "nftsmc_arbnn", out)
    assert report.trajectory == "aperiodic"  # from the run's parameter file
    assert report.replayed == report.compared == report.identical == STEPS
    assert all(d.max_abs == 0.0 and d.rms == 0.0 for d in report.differences)
    # Bitwise: the commands as CDR bytes, and every array of /controller_state.
    assert _topic_raw(out, "/robot_joint_commands") == _topic_raw(recorded, "/robot_joint_commands")
    a, b = read_run(recorded), read_run(out)
    for name, values in a.signals.items():
        assert np.array_equal(values.view(np.int64), b[name].view(np.int64)), name
    assert np.array_equal(a.nn_weight_norm, b.nn_weight_norm)
    # The original joint states travel unchanged.
    assert _topic_raw(out, "/joint_states") == _topic_raw(recorded, "/joint_states")


def test_replay_with_another_controller_differs(recorded: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pid"
    code = replay_cli.main([str(recorded), "--controller", "pid", "--output", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "identical (bitwise): no" in text and "joint1: max |diff| =" in text
    result = read_run(out)
    assert result.controller == "pid" and result.steps == STEPS
    # PID (P = 100, I = 50, D = 100) on the recorded states: U = -(P e + I sum(e dt) + D e').
    e = result["position"] - result["reference_position"]
    de = result["velocity"] - result["reference_velocity"]
    dt = np.diff(result.time, prepend=result.time[0])[:, None]
    expected = -(100.0 * e + 50.0 * np.cumsum(e * dt, axis=0) + 100.0 * de)
    np.testing.assert_allclose(result["effort"], expected, rtol=1e-9, atol=1e-12)
    assert len(_topic_raw(out, "/robot_joint_commands")) == STEPS


def test_config_file_changes_the_commands(recorded: Path, tmp_path: Path) -> None:
    # A gain in a config file changes the commands; the trajectory stays the recorded one.
    config = tmp_path / "pid.yaml"
    config.write_text("controller:\n  ros__parameters:\n    controller_type: pid\n    kp: [1.0, 1.0]\n")
    report = replay.replay(recorded, "pid", tmp_path / "cfg", config_file=config, trajectory="aperiodic")
    assert report.trajectory == "aperiodic" and report.identical == 0


def test_trajectory_that_disagrees_with_the_recording_is_refused(recorded: Path, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # The bag recorded the aperiodic reference: --trajectory periodic would relabel it.
    code = replay_cli.main([str(recorded), "--controller", "pid", "--trajectory", "periodic",
                        "--output", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "'periodic'" in err[0] and "'aperiodic'" in err[0] and "recorded reference" in err[0]
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--controller", "lqr"], "--controller"),
        (["--controller", "pid", "--trajectory", "circle"], "--trajectory"),
    ],
)
def test_bad_input_exits_2(recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           args: list[str], expected: str) -> None:
    code = replay_cli.main([str(recorded), *args, "--output", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and expected in err[0]


def test_existing_output_and_missing_bag_exit_2(recorded: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "taken").mkdir()
    assert replay_cli.main([str(recorded), "--controller", "pid", "--output", str(tmp_path / "taken")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert replay_cli.main([str(tmp_path / "nosuch"), "--controller", "pid"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such bag" in err[0]
