"""arm-score: RMSE of synthetic bags with a known answer, where the trajectory comes from, bad bags.

The bags are written here with rosbags' Writer (arm_controller.bags.write, the nodes' message
layouts): q = qd + a known error, so the position RMSE is analytic; the measured velocity
is constant and so is its low-pass (the filter starts on the first sample), so the velocity
RMSE is the known offset to the recorded reference velocity.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from bag_helpers import write_synthetic_bag
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from arm_controller.cli import score as score_cli
from arm_controller.trajectories import ReferenceSample, make_reference

N, DT = 1000, 1e-3  # 1 s at 1 kHz
E1 = 2.5e-4  # constant position error of joint 1 [rad]
A2, F2 = 4e-4, 5.0  # joint 2: A2 sin(2 pi F2 t), whole periods over the run
V = (0.3, -0.2)  # measured velocity [rad/s]
VREF = (0.1, 0.05)  # recorded reference velocity [rad/s]


def periodic_with_constant_velocity(t: float) -> ReferenceSample:
    ref = make_reference("periodic").sample(t)
    return ReferenceSample(ref.position, VREF, ref.acceleration)


def error(t: float) -> tuple[float, float]:
    return E1, A2 * math.sin(2 * math.pi * F2 * t)


EXPECTED_POSITION = (E1, A2 / math.sqrt(2))
EXPECTED_VELOCITY = (abs(V[0] - VREF[0]), abs(V[1] - VREF[1]))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """runs/<time>/ with two bags named <controller>-<trajectory>."""
    root = tmp_path_factory.mktemp("runs")
    for controller in ("nftsmc", "nftsmc_arbnn"):
        write_synthetic_bag(root / f"{controller}-periodic", N, DT, reference=periodic_with_constant_velocity,
                            position_error=error, velocity=V, controller=controller)
    return root


def run_score(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = score_cli.main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_known_rmse_in_json(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_score(capsys, str(run_dir), "--format", "json")
    assert code == 0, err
    runs = json.loads(out)["runs"]
    assert [r["controller"] for r in runs] == ["nftsmc", "nftsmc_arbnn"]  # the paper's order
    for r in runs:
        assert set(r) == {"controller", "trajectory", "engine", "seed", "duration_s", "steps", "rmse", "wall_s", "bag"}
        assert r["trajectory"] == "periodic" and r["engine"] == "bag" and r["steps"] == N
        assert r["seed"] == -1  # no parameter file beside these bags
        assert r["duration_s"] == pytest.approx(N * DT)
        assert r["rmse"]["position"] == pytest.approx(EXPECTED_POSITION, rel=1e-9)
        assert r["rmse"]["velocity"] == pytest.approx(EXPECTED_VELOCITY, rel=1e-9)


def test_table_has_paper_layout(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_score(capsys, str(run_dir / "nftsmc-periodic"))
    assert code == 0
    assert "Table 2: RMSE, periodic trajectory" in out
    row = next(line for line in out.splitlines() if line.startswith("NFTSMC "))
    cells = [c.split() for c in row.split("|")[1:]]
    # J1 position in 1e-4 rad, the paper's 15.0, and the ratio.
    assert float(cells[0][0]) == pytest.approx(E1 / 1e-4, abs=1e-3)
    assert float(cells[0][1]) == pytest.approx(15.0)
    assert float(cells[2][0]) == pytest.approx(A2 / math.sqrt(2) / 1e-4, abs=1e-3)


def test_trajectory_from_params_file_then_reference(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A graph run's layout: the parameter files beside the bag name the trajectory and the seed.
    bag = write_synthetic_bag(tmp_path / "my-bag", 50, DT, reference=make_reference("aperiodic").sample,
                              position_error=error, velocity=V)
    params = tmp_path / "params"
    params.mkdir()
    (params / "my-bag-controller.yaml").write_text(
        "controller:\n  ros__parameters:\n    controller_type: nftsmc\n    trajectory: aperiodic\n")
    (params / "my-bag-plant.yaml").write_text("plant:\n  ros__parameters:\n    seed: 7\n    duration: 0.05\n")
    code, out, err = run_score(capsys, str(bag), "--format", "json")
    assert code == 0, err
    (r,) = json.loads(out)["runs"]
    assert (r["trajectory"], r["seed"], r["duration_s"]) == ("aperiodic", 7, 0.05)
    # Without them (and with a name that says nothing) the recorded reference identifies it.
    shutil.rmtree(params)
    code, out, err = run_score(capsys, str(bag), "--format", "json")
    assert code == 0 and err == ""
    assert json.loads(out)["runs"][0]["trajectory"] == "aperiodic"


def test_unknown_trajectory_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def odd(t: float) -> ReferenceSample:
        return ReferenceSample((0.123, t), (0.0, 1.0), (0.0, 0.0))

    bag = write_synthetic_bag(tmp_path / "somewhere", 20, DT, reference=odd, position_error=error, velocity=V)
    code, out, err = run_score(capsys, str(bag), "--format", "json")
    assert code == 0
    assert json.loads(out)["runs"][0]["trajectory"] == "unknown"
    assert "trajectory unknown" in err and str(bag) in err


def _one_line_exit_2(capsys: pytest.CaptureFixture[str], path: Path, *must: str) -> str:
    code, out, err = run_score(capsys, str(path))
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("arm-score: ") and str(path) in lines[0]
    for text in must:
        assert text in lines[0]
    return lines[0]


def test_nonexistent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _one_line_exit_2(capsys, tmp_path / "nosuch", "no such")


def test_empty_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    _one_line_exit_2(capsys, tmp_path / "empty", "no bag")


def test_foreign_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = get_typestore(Stores.ROS2_KILTED)
    String = store.types["std_msgs/msg/String"]
    path = tmp_path / "chatter"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for k in range(3):
            writer.write(conn, k, bytes(store.serialize_cdr(String(data=f"hello {k}"), "std_msgs/msg/String")))
    _one_line_exit_2(capsys, path, "/controller_state")


def test_truncated_mcap(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "truncated"
    shutil.copytree(run_dir / "nftsmc-periodic", bag)
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    _one_line_exit_2(capsys, bag, "truncated")


def test_bag_without_metadata(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # What a recorder killed before closing leaves: the .mcap, no metadata.yaml.
    bag = tmp_path / "unclosed"
    shutil.copytree(run_dir / "nftsmc-periodic", bag)
    (bag / "metadata.yaml").unlink()
    _one_line_exit_2(capsys, bag, "metadata.yaml")


def test_console_script(run_dir: Path) -> None:
    script = Path(sys.executable).parent / "arm-score"
    if not script.exists():
        pytest.skip("arm-score is not installed in this environment (make setup)")
    proc = subprocess.run([str(script), str(run_dir), "--format", "json"], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["runs"]) == 2
