"""Issue 9, bags off the happy path: run status in the bag, honest offline tools, chunk CRCs.

Mostly ROS-free: small bags written with arm_controller.bags.write (bag_helpers), carrying
the run status the recorder would write. Three short graph runs check the recorder itself:
SIGINT marks the bag ``interrupted``, a full disk (a 2 MiB tmpfs, when this user may mount
one) marks it ``failed`` and leaves it readable or recoverable, and an output that cannot
be created ends it at start-up (exit 2, one line).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import yaml
from bag_helpers import write_result_bag
from graph_helpers import WAIT, Graph, plant_values, wait_file_size
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader

from arm_controller.analysis.metrics import score_run
from arm_controller.bags import write as bagwrite
from arm_controller.bags.read import read_run
from arm_controller.bags.recover import recover
from arm_controller.bags.runstatus import read_status, to_custom_data
from arm_controller.cli import plot as plot_cli
from arm_controller.cli import replay as replay_cli
from arm_controller.cli import score as score_cli
from arm_controller.cli.recover import main as recover_main
from arm_controller.engines import replay
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.paths import config_dir
from arm_controller.result import COMPLETE, DIVERGED, FAILED, INTERRUPTED, TIMED_OUT, RunResult, RunStatus
from arm_sim.params import to_parameters

DT = 1e-4
STEPS = 400  # 0.04 s


def inprocess(controller: str = "nftsmc", trajectory: str = "periodic", steps: int = STEPS) -> RunResult:
    plant = load_plant(config_dir(), {"duration": steps * DT, "seed": 4})
    return run_inprocess(plant, load_controller(config_dir(), controller, {"trajectory": trajectory}))


@pytest.fixture(scope="module")
def result() -> RunResult:
    return inprocess()


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory, result: RunResult) -> Path:
    return write_result_bag(tmp_path_factory.mktemp("good") / "nftsmc-periodic", result)


def status_of(kind: str, steps: int, planned: int = STEPS * 4, time_s: float = 0.0014, detail: str = "") -> RunStatus:
    return RunStatus(kind, time_s, planned, steps, detail=detail, controller="nftsmc", trajectory="periodic", seed=4,
                     duration_s=planned * DT)


def one_line(capsys: pytest.CaptureFixture[str], code: int, prog: str, *must: str) -> str:
    out = capsys.readouterr()
    assert code == 2, out
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err
    assert lines[0].startswith(f"{prog}: "), lines[0]
    for text in must:
        assert text in lines[0], lines[0]
    return lines[0]


# -- run status: what the tools take ---------------------------------------------------------------


@pytest.mark.parametrize("kind", [INTERRUPTED, DIVERGED, TIMED_OUT, FAILED, None])
def test_score_plot_replay_take_only_complete_runs(kind: str | None, result: RunResult, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # None: a bag from before run statuses, with no plan beside it: its status is unknown.
    status = status_of(kind, result.steps) if kind else None
    bag = write_result_bag(tmp_path / "nftsmc-periodic", result, status=status)
    words = (str(bag), (kind or "unknown").replace("_", " ")) + (("at t = 0.0014 s",) if kind else ())
    line = one_line(capsys, score_cli.main([str(bag)]), "arm-score", *words, "--partial")
    print(line)
    one_line(capsys, plot_cli.main([str(bag), "--out", str(tmp_path / "fig")]), "arm-plot", *words)
    assert not (tmp_path / "fig").exists()
    one_line(capsys, replay_cli.main([str(bag), "--controller", "pid", "--output", str(tmp_path / "r")]),
             "arm-replay", *words)
    assert not (tmp_path / "r").exists()


def test_old_bag_with_its_plan_beside_it_is_complete(result: RunResult, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    bag = write_result_bag(run / "nftsmc-periodic", result, status=None)
    (run / "params").mkdir()
    (run / "params" / "nftsmc-periodic-recorder.yaml").write_text(
        yaml.safe_dump({"recorder": {"ros__parameters": {"expected_steps": result.steps}}}))
    assert score_cli.main([str(bag), "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"][0]["steps"] == result.steps
    (run / "params" / "nftsmc-periodic-recorder.yaml").write_text(
        yaml.safe_dump({"recorder": {"ros__parameters": {"expected_steps": 2 * result.steps}}}))
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", "unknown",
             f"{result.steps} of {2 * result.steps} planned")


def test_partial_json_reports_what_was_recorded(result: RunResult, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_result_bag(tmp_path / "nftsmc-periodic", result,
                           status=status_of(INTERRUPTED, result.steps, time_s=(result.steps - 1) * DT))
    assert score_cli.main([str(bag), "--partial", "--format", "json"]) == 0
    (run,) = json.loads(capsys.readouterr().out)["runs"]
    assert run["status"] == INTERRUPTED and run["planned_steps"] == 4 * STEPS
    assert run["steps"] == result.steps  # recorded, not planned
    assert run["duration_s"] == pytest.approx(result.steps * DT)  # recorded, not the planned 4x
    assert run["status_time_s"] == pytest.approx((result.steps - 1) * DT)
    assert run["rmse"]["position"] == pytest.approx(list(score_run(result).position), rel=1e-12)
    # The complete run's JSON keeps the contract's keys.
    good = write_result_bag(tmp_path / "done" / "nftsmc-periodic", result)
    assert score_cli.main([str(good), "--format", "json"]) == 0
    assert "status" not in json.loads(capsys.readouterr().out)["runs"][0]


def _row(table: str, label: str) -> str:
    return next(line for line in table.splitlines() if line.startswith(label))


def test_partial_table_marks_the_cells(result: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pid = inprocess("pid")
    interrupted = write_result_bag(tmp_path / "a" / "nftsmc-periodic", result,
                                   status=status_of(INTERRUPTED, result.steps, time_s=0.0399))
    diverged = write_result_bag(tmp_path / "b" / "pid-periodic", pid, status=RunStatus(
        DIVERGED, 0.0014, 4 * STEPS, pid.steps, "plant state became non-finite", "pid", "periodic", 4))
    assert score_cli.main([str(interrupted), str(diverged), "--partial"]) == 0
    table = capsys.readouterr().out
    row = _row(table, "NFTSMC ")
    cells = [c.split() for c in row.split("|")[1:]]
    assert all(c[0].endswith("*") for c in cells)  # the number is marked
    assert float(cells[0][0].rstrip("*")) == pytest.approx(score_run(result).position[0] / 1e-4, abs=1e-3)
    assert f"* NFTSMC: interrupted at t = 0.0399 s, {result.steps} of {4 * STEPS} planned steps" in table
    pid_row = _row(table, "PID ")
    assert pid_row.count("diverged at t = 0.0014 s") == 4
    assert not any(ch.isdigit() for ch in pid_row.replace("diverged at t = 0.0014 s", ""))  # never a number


def test_a_run_whose_rmse_is_not_finite_never_prints_a_number(result: RunResult, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    broken = inprocess()
    for name in ("position", "velocity"):
        broken.signals[name][STEPS // 2:] = np.inf
    bag = write_result_bag(tmp_path / "nftsmc-periodic", broken, status=status_of(FAILED, broken.steps))
    assert score_cli.main([str(bag), "--partial"]) == 0
    row = _row(capsys.readouterr().out, "NFTSMC ")
    assert row.count("not finite") == 4 and "inf" not in row and "nan" not in row
    assert score_cli.main([str(bag), "--partial", "--format", "json"]) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]  # valid JSON: null, not NaN/Infinity
    assert run["rmse"]["position"] == [None, None]


# -- content over names ----------------------------------------------------------------------------


def _copy_with_duplicates(source: Path, target: Path, extra: int) -> Path:
    """``source`` with ``extra`` /controller_state messages repeated (what an orphan controller adds)."""
    with AnyReader([source]) as reader, bagwrite.RunBagWriter(target) as writer:
        writer.set_status(read_status(source))  # type: ignore[arg-type]
        repeated = 0
        for conn, stamp, raw in reader.messages():
            writer.write_raw(conn.topic, stamp, bytes(raw))
            if conn.topic == "/controller_state" and repeated < extra:
                writer.write_raw(conn.topic, stamp, bytes(raw))
                repeated += 1
    return target


def test_cross_talk_polluted_bag_is_refused_even_partial(good: Path, result: RunResult, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    polluted = _copy_with_duplicates(good, tmp_path / "nftsmc-periodic", extra=37)
    for extra_args in ([], ["--partial"]):
        one_line(capsys, score_cli.main([str(polluted), *extra_args]), "arm-score", "polluted",
                 f"{result.steps + 37} /controller_state", "37 repeated stamp(s)")
    # More states than planned, stamps all distinct: also not complete.
    more = write_result_bag(tmp_path / "more" / "nftsmc-periodic", result, status=status_of(
        COMPLETE, result.steps, planned=result.steps - 50))
    one_line(capsys, score_cli.main([str(more), "--partial"]), "arm-score", "polluted", f"{result.steps - 50} planned")


def test_renamed_bag_is_refused(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    renamed = tmp_path / "nftsmc-aperiodic"
    shutil.copytree(good, renamed)
    line = one_line(capsys, score_cli.main([str(renamed)]), "arm-score", "bag name", "'aperiodic'",
                    "recorded reference", "'periodic'")
    print(line)
    other = tmp_path / "pid-periodic"
    shutil.copytree(good, other)
    one_line(capsys, score_cli.main([str(other)]), "arm-score", "'pid'", "controller_type", "'nftsmc'")
    one_line(capsys, plot_cli.main([str(renamed), "--out", str(tmp_path / "f")]), "arm-plot", "'aperiodic'")


def test_params_beside_the_bag_must_agree_with_it(good: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # Two runs into one directory: the second overwrote the first's params/ (issue 9, item 5).
    run = tmp_path / "run"
    bag = run / "nftsmc-periodic"
    shutil.copytree(good, bag)
    (run / "params").mkdir()
    plant_file = run / "params" / "nftsmc-periodic-plant.yaml"
    plant_file.write_text(yaml.safe_dump({"plant": {"ros__parameters": {"seed": 9, "duration": 0.04}}}))
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", "seed", "9", "4", "run status")
    plant_file.write_text(yaml.safe_dump({"plant": {"ros__parameters": {"seed": 4, "duration": 0.04}}}))
    assert score_cli.main([str(bag), "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"][0]["seed"] == 4


def test_replay_refuses_a_trajectory_or_controller_file_that_disagrees(good: Path, tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = replay_cli.main([str(good), "--controller", "pid", "--trajectory", "aperiodic", "--output", str(out)])
    one_line(capsys, code, "arm-replay", "'aperiodic'", "'periodic'", "recorded reference")
    run = tmp_path / "run"
    bag = run / "nftsmc-periodic"
    shutil.copytree(good, bag)
    (run / "params").mkdir()
    (run / "params" / "nftsmc-periodic-controller.yaml").write_text(yaml.safe_dump(
        {"controller": {"ros__parameters": {"controller_type": "pid", "trajectory": "periodic"}}}))
    code = replay_cli.main([str(bag), "--controller", "pid", "--output", str(out)])
    one_line(capsys, code, "arm-replay", "controller", "'pid'", "'nftsmc'")
    assert not out.exists()
    # Agreeing flags are fine, and the new bag carries a complete status with the replayed controller.
    assert replay_cli.main([str(good), "--controller", "pid", "--trajectory", "periodic", "--output", str(out)]) == 0
    capsys.readouterr()
    status = read_status(out)
    assert status is not None and status.complete and status.controller == "pid"
    assert status.recorded_steps == STEPS


# -- chunk CRCs ------------------------------------------------------------------------------------


def _chunk_crcs(bag: Path) -> list[tuple[int, int, int]]:
    """(offset, length, CRC) of every chunk, from mcap's seeking reader (CRCs validated)."""
    from mcap.reader import make_reader

    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        count = sum(1 for _ in reader.iter_messages())
        summary = reader.get_summary()
        assert summary is not None
        assert count == summary.statistics.message_count  # type: ignore[union-attr]
        out = []
        for index in summary.chunk_indexes:
            assert index.compression == "zstd"  # every bag written here: zstd chunks by default
            stream.seek(index.chunk_start_offset + 1 + 8 + 24)
            out.append((index.chunk_start_offset, index.chunk_length, int.from_bytes(stream.read(4), "little")))
    return out


def test_new_bags_carry_chunk_crcs_readable_by_mcap_and_rosbags(tmp_path: Path) -> None:
    long_run = inprocess(steps=4000)  # several 1 MiB chunks
    bag = write_result_bag(tmp_path / "nftsmc-periodic", long_run)
    crcs = _chunk_crcs(bag)
    assert len(crcs) >= 2 and all(crc != 0 for _, _, crc in crcs)
    with AnyReader([bag]) as reader:  # rosbags checks every non-zero CRC while reading
        assert sum(1 for _ in reader.messages()) == 3 * long_run.steps
    # arm-replay's and arm-bag-recover's bags too.
    report = replay.replay(bag, "pid", tmp_path / "replayed")
    assert report.replayed == long_run.steps
    assert all(crc != 0 for _, _, crc in _chunk_crcs(tmp_path / "replayed"))
    assert all(crc != 0 for _, _, crc in _chunk_crcs(recover(bag, tmp_path / "recovered").output))


def test_flipped_bit_in_a_chunk_is_exit_2(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "nftsmc-periodic"
    shutil.copytree(good, bag)
    (offset, length, _crc), *_ = _chunk_crcs(bag)
    (mcap_file,) = bag.glob("*.mcap")
    data = bytearray(mcap_file.read_bytes())
    data[offset + length // 2] ^= 0x04  # one bit inside the chunk's records
    mcap_file.write_bytes(bytes(data))
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", str(bag), "checksum")
    one_line(capsys, plot_cli.main([str(bag), "--out", str(tmp_path / "f")]), "arm-plot", "checksum")
    one_line(capsys, replay_cli.main([str(bag), "--controller", "pid", "--output", str(tmp_path / "r")]), "arm-replay")
    from mcap.reader import make_reader
    from mcap.stream_reader import CRCValidationError

    with mcap_file.open("rb") as stream, pytest.raises(CRCValidationError):
        for _ in make_reader(stream, validate_crcs=True).iter_messages():
            pass


def test_status_readable_by_rosbags_alone_and_by_mcap_alone(tmp_path: Path, result: RunResult) -> None:
    status = status_of(DIVERGED, result.steps, detail="plant state became non-finite at t = 0.0014 s")
    bag = write_result_bag(tmp_path / "nftsmc-periodic", result, status=status)
    expected = to_custom_data(status)
    assert read_status(bag) == status
    with Reader(bag) as reader:
        custom = reader.storage.metadata.custom  # type: ignore[attr-defined]
    assert {k: v for k, v in custom.items() if k.startswith("arm_controller.")} == expected
    from mcap.reader import make_reader

    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        (record,) = [m for m in make_reader(stream).iter_metadata() if m.name == "rosbag2"]
    embedded = yaml.safe_load(record.metadata["serialized_metadata"])["custom_data"]
    assert {k: v for k, v in embedded.items() if k.startswith("arm_controller.")} == expected


# -- arm-bag-recover -------------------------------------------------------------------------------


def _killed_copy(good: Path, run: Path) -> Path:
    """What a recorder killed mid-run leaves: the .mcap cut after its first chunk, no metadata.yaml."""
    bag = run / "nftsmc-periodic"
    shutil.copytree(good, bag)
    (offset, length, _), *_ = _chunk_crcs(bag)
    (bag / "metadata.yaml").unlink()
    (mcap_file,) = bag.glob("*.mcap")
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: offset + length + 4000])  # the first chunk, its indexes, then cut
    (run / "params").mkdir()
    (run / "params" / "nftsmc-periodic-recorder.yaml").write_text(
        yaml.safe_dump({"recorder": {"ros__parameters": {"expected_steps": 10 * STEPS}}}))
    return bag


@contextmanager
def tmpfs(where: Path, options: str) -> Iterator[Path]:
    """A small tmpfs mounted at ``where`` (root only; skips when the sandbox refuses it)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    where.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True,
                          text=True, check=False)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=False)


@contextmanager
def read_only_dir(where: Path) -> Iterator[Path]:
    """A directory nobody may write into (a read-only tmpfs as root, mode 0555 otherwise)."""
    if os.geteuid() == 0:
        with tmpfs(where, "size=64k,ro") as path:
            yield path
    else:
        where.mkdir()
        where.chmod(0o555)
        try:
            yield where
        finally:
            where.chmod(0o755)


def test_recovered_bag_is_interrupted_with_planned_and_recorded_steps(good: Path, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    big = write_result_bag(tmp_path / "src" / "nftsmc-periodic", inprocess(steps=4000))
    bag = _killed_copy(big, tmp_path / "run")
    out = recover(bag, tmp_path / "recovered")
    status = read_status(out.output)
    assert status is not None and status.status == INTERRUPTED and "arm-bag-recover" in status.detail
    assert status.recorded_steps == out.counts["/controller_state"] > 0
    assert status.planned_steps == 10 * STEPS and status.controller == "nftsmc"
    one_line(capsys, score_cli.main([str(out.output)]), "arm-score", "interrupted")
    assert score_cli.main([str(out.output), "--partial", "--format", "json"]) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["steps"] == status.recorded_steps and run["status"] == INTERRUPTED


def test_recover_to_an_unwritable_place_leaves_nothing_and_the_retry_works(
        good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    big = write_result_bag(tmp_path / "src" / "nftsmc-periodic", inprocess(steps=4000))
    bag = _killed_copy(big, tmp_path / "run")
    with read_only_dir(tmp_path / "ro") as ro:
        line = one_line(capsys, recover_main([str(bag), str(ro / "out")]), "arm-bag-recover", str(ro / "out"))
        print(line)
        assert list(ro.iterdir()) == []
    # A parent that is a file, or missing: one line, nothing created.
    one_line(capsys, recover_main([str(bag), str(bag / "metadata.none" / "x")]), "arm-bag-recover")
    one_line(capsys, recover_main([str(bag), str(tmp_path / "nosuch" / "out")]), "arm-bag-recover", "no such")
    assert not (tmp_path / "nosuch").exists()
    # The retry in a good place works.
    assert recover_main([str(bag), str(tmp_path / "out")]) == 0
    assert "message(s)" in capsys.readouterr().out
    assert read_run(tmp_path / "out").steps > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging directory left


def test_recover_on_a_full_disk_leaves_nothing_and_the_retry_works(good: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    big = write_result_bag(tmp_path / "src" / "nftsmc-periodic", inprocess(steps=8000))
    bag = _killed_copy(big, tmp_path / "run")
    with tmpfs(tmp_path / "small", "size=256k") as small:
        line = one_line(capsys, recover_main([str(bag), str(small / "out")]), "arm-bag-recover",
                        f"no space left on the disk holding {small}")
        print(line)
        assert list(small.iterdir()) == []
    assert recover_main([str(bag), str(tmp_path / "out")]) == 0
    capsys.readouterr()


# -- write errors in the bag writer (ENOSPC injected) ----------------------------------------------


def test_write_error_cuts_the_failed_chunk_and_the_bag_still_closes(tmp_path: Path, result: RunResult,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    budget = {"bytes": 2_500_000}  # room for two chunks
    real_write = bagwrite._WriteAll.write

    def write(self: bagwrite._WriteAll, data: bytes | bytearray | memoryview) -> int:
        size = len(memoryview(data).cast("B"))
        if budget["bytes"] < size:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        budget["bytes"] -= size
        return real_write(self, data)

    monkeypatch.setattr(bagwrite._WriteAll, "write", write)
    bag = tmp_path / "nftsmc-periodic"
    writer = bagwrite.CrcWriter(bag, version=9, storage_plugin=bagwrite.StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=bagwrite.run_typestore())
    failed = None
    for k in range(200_000):
        try:
            writer.write(conn, k, b"\x00\x01\x00\x00" + bytes(60))
        except OSError as exc:
            failed = exc
            break
    assert failed is not None and failed.errno == errno.ENOSPC and str(bag) in str(failed.filename)
    written = writer.counts[conn.id]
    assert 0 < written < k
    budget["bytes"] = 10**9  # the disk lets the summary through
    writer.set_status(status_of(FAILED, 0, detail="write error"))
    writer.close()
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == written
        assert reader.duration > 0
    assert all(crc != 0 for _, _, crc in _chunk_crcs(bag))
    status = read_status(bag)
    assert status is not None and status.status == FAILED


# -- unwritable outputs, odd paths ------------------------------------------------------------------


def test_unwritable_outputs_are_one_line(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("not a directory")
    one_line(capsys, plot_cli.main([str(good), "--out", str(a_file)]), "arm-plot", "--out", str(a_file))
    one_line(capsys, plot_cli.main([str(good), "--out", str(a_file / "figs")]), "arm-plot", "--out")
    one_line(capsys, replay_cli.main([str(good), "--controller", "pid", "--output", str(a_file / "new")]),
             "arm-replay", "--output", str(a_file))
    with read_only_dir(tmp_path / "ro") as ro:
        one_line(capsys, plot_cli.main([str(good), "--out", str(ro / "figs")]), "arm-plot", "--out")
        one_line(capsys, replay_cli.main([str(good), "--controller", "pid", "--output", str(ro / "new")]), "arm-replay")
        assert list(ro.iterdir()) == []
    # A bag path that is a file, for every tool.
    one_line(capsys, score_cli.main([str(a_file)]), "arm-score", "not a bag")
    one_line(capsys, plot_cli.main([str(a_file), "--out", str(tmp_path / "f")]), "arm-plot", "not a bag")
    one_line(capsys, replay_cli.main([str(a_file), "--controller", "pid"]), "arm-replay", "not a bag")


def test_closed_stdout_is_one_line(good: Path) -> None:
    for module in ("arm_controller.cli.score",):
        proc = subprocess.Popen([sys.executable, "-m", module, str(good), "--format", "json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=WAIT) == 2
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "standard output closed" in lines[0], err


# -- arm-plot: short and diverged runs ------------------------------------------------------------


def test_plot_of_a_two_sample_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_result_bag(tmp_path / "nftsmc_arbnn-periodic", inprocess("nftsmc_arbnn", steps=2))
    assert read_run(bag).steps == 2
    assert plot_cli.main([str(bag), "--out", str(tmp_path / "f")]) == 0
    written = capsys.readouterr().out.split()
    assert len(written) == 8  # reference, 4 tracking, error, effort, Fig. 17: as for any run
    for png in written:
        assert matplotlib.image.imread(png).std() > 0.01, png


def test_plot_of_a_diverged_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = inprocess("pid", steps=200)
    for name in ("position", "velocity", "effort"):
        values = run.signals[name]
        values[120:] = np.geomspace(1.0, 1e300, 80)[:, None]
        values[170:] = np.inf
        values[185:] = np.nan
    bag = write_result_bag(tmp_path / "pid-periodic", run, status=RunStatus(
        DIVERGED, 0.0169, 10 * STEPS, run.steps, "plant state became non-finite", "pid", "periodic", 4))
    one_line(capsys, plot_cli.main([str(bag), "--out", str(tmp_path / "f")]), "arm-plot", "diverged at t = 0.0169 s")
    assert plot_cli.main([str(bag), "--out", str(tmp_path / "f"), "--partial"]) == 0
    written = capsys.readouterr().out.split()
    assert len(written) == 7
    for png in written:
        assert matplotlib.image.imread(png).std() > 0.01, png


# -- the recorder (short graph runs) -----------------------------------------------------------------


def _graph(tmp_path: Path, g: Graph, output: Path, duration: float, controller_type: str = "nftsmc",
           **gains: object) -> int:
    plant = start_on_reference(load_plant(config_dir(), {"duration": duration, "seed": 2}), "periodic")
    controller = load_controller(config_dir(), controller_type, dict(gains))
    g.start("recorder", {"output": str(output), "expected_steps": plant.steps, "controller_type": controller_type,
                         "trajectory": "periodic", "seed": 2, "duration": duration})
    g.start("controller", to_parameters(controller))
    g.start("plant", plant_values(plant, expected_subscribers=2, max_lead_steps=500))
    return plant.steps


def test_recorder_sigint_marks_the_bag_interrupted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "nftsmc-periodic"
    with DomainLease() as lease, Graph(tmp_path / "logs", lease) as g:
        planned = _graph(tmp_path, g, bag, 3.0)
        wait_file_size(lambda: sorted(bag.glob("*.mcap")), 1_200_000, g.procs["recorder"])  # > one chunk
        sent = time.monotonic()
        g.procs["recorder"].popen.send_signal(signal.SIGINT)
        code = g.wait_exit("recorder", timeout=10.0)
        took = time.monotonic() - sent
    print(f"recorder stopped {took:.2f} s after SIGINT")
    assert code == 0 and took < 2.0, g.log("recorder")
    status = read_status(bag)
    assert status is not None and status.status == INTERRUPTED, g.log("recorder")
    assert 0 < status.recorded_steps < planned == status.planned_steps
    assert (status.controller, status.trajectory, status.seed, status.duration_s) == ("nftsmc", "periodic", 2, 3.0)
    assert status.time_s == pytest.approx((status.recorded_steps - 1) * DT, abs=2 * DT)
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", "interrupted at t = ", f"of {planned} planned")
    assert score_cli.main([str(bag), "--partial", "--format", "json"]) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["status"] == INTERRUPTED and run["steps"] == read_run(bag).steps < planned
    assert run["seed"] == 2


def test_recorder_marks_a_diverged_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "pid-periodic"
    with DomainLease() as lease, Graph(tmp_path / "logs", lease) as g:
        _graph(tmp_path, g, bag, 0.5, "pid", kp=[1e9, 1e9])  # diverges within a millisecond
        assert g.wait_exit("plant") == 4, g.log("plant")
        g.stop("recorder")
    status = read_status(bag)
    assert status is not None and status.status == DIVERGED, g.log("recorder")
    assert "non-finite" in status.detail and 0 < status.time_s < 0.01
    assert status.recorded_steps == read_run(bag).steps < status.planned_steps
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", f"diverged at t = {status.time_s:.6g} s")
    assert score_cli.main([str(bag), "--partial"]) == 0
    assert _row(capsys.readouterr().out, "PID ").count(f"diverged at t = {status.time_s:.6g} s") == 4


def test_recorder_output_that_cannot_be_created_is_exit_2(tmp_path: Path) -> None:
    taken = tmp_path / "taken"
    taken.mkdir()
    with DomainLease() as lease, Graph(tmp_path / "logs", lease) as g, read_only_dir(tmp_path / "ro") as ro:
        cases = {"exists": taken, "missing": tmp_path / "nosuch" / "bag", "readonly": ro / "bag"}
        for name, output in cases.items():
            g.start("recorder", {"output": str(output)}, name=name)
        for name, output in cases.items():
            assert g.wait_exit(name) == 2, g.log(name)
            lines = g.log(name).strip().splitlines()
            assert len(lines) == 1 and "parameter 'output'" in lines[0] and str(output.parent) in lines[0], lines
        assert list(ro.iterdir()) == [] and not (tmp_path / "nosuch").exists()


def test_recorder_on_a_full_disk_marks_the_run_failed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with tmpfs(tmp_path / "disk", "size=2m") as disk:
        bag = disk / "nftsmc-periodic"
        with DomainLease() as lease, Graph(tmp_path / "logs", lease) as g:
            _graph(tmp_path, g, bag, 2.0)
            code = g.wait_exit("recorder")
            log = g.log("recorder")
        assert code == 6, log
        assert f"no space left on the disk holding {disk}" in log
        assert sum("write error" in line for line in log.splitlines()) == 1
        kept = tmp_path / "kept"
        shutil.copytree(bag, kept / bag.name)  # before the tmpfs goes
    bag = kept / bag.name
    status = read_status(bag)
    if status is not None:  # the summary fitted once the failed chunk was cut off
        assert status.status == FAILED and "no space left" in status.detail
        one_line(capsys, score_cli.main([str(bag)]), "arm-score", "failed")
        assert score_cli.main([str(bag), "--partial", "--format", "json"]) == 0
        assert json.loads(capsys.readouterr().out)["runs"][0]["steps"] > 1000
    else:  # left as a killed recorder leaves it: recoverable
        assert recover(bag, kept / "recovered").counts["/controller_state"] > 1000
