"""Issue 16 item 16: each misleading message replaced by a true one-line message.

Each test states the message before the change; each asserts the new one (exit status,
one line, the words that name the cause).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arm_controller import wire

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def tool(name: str, *args: str, limit: tuple[int, int] | None = None, timeout: float = 300,
         cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    def preexec() -> None:
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_NOFILE, limit)

    return subprocess.run([str(BIN / name), *args], capture_output=True, text=True, timeout=timeout, check=False,
                          preexec_fn=preexec, cwd=cwd or REPO, env={**os.environ})


def one_line(proc: subprocess.CompletedProcess[str], prog: str, *must: str, code: int = 2) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{prog}: "), lines[0]
    for text in must:
        assert text in lines[0], (text, lines[0])
    return lines[0]


RUN = ("--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01", "--no-progress")


# -- --namespace: ROS name rules and length --------------------------------------------------------


def test_namespace_limit_is_what_rcl_allows() -> None:
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_namespace import validate_namespace

    longest = "/" + "a" * (wire.NAMESPACE_MAX_LENGTH - 1)
    assert wire.check_namespace(longest) == longest
    validate_namespace(longest)
    validate_full_topic_name(longest + wire.LONGEST_RUN_NAME, is_service=True)
    with pytest.raises(Exception, match="length should not exceed"):
        validate_full_topic_name(longest + "a" + wire.LONGEST_RUN_NAME, is_service=True)


def test_long_namespace_is_refused_by_the_cli(tmp_path: Path) -> None:
    # Before: accepted; the composed graph then exited with status 1 ("namespace should not
    # exceed 'RMW_NAMESPACE_MAX_NAME_LENGTH'" deep in its log), after the bag directory was made.
    for length in (300, wire.NAMESPACE_MAX_LENGTH + 1):
        proc = tool("arm-experiment", "--engine", "composed", *RUN, "--namespace", "/" + "a" * (length - 1),
                    "--output-dir", str(tmp_path / "out"))
        one_line(proc, "arm-experiment", "--namespace", f"got a namespace of {length} characters",
                 f"at most {wire.NAMESPACE_MAX_LENGTH}")
        assert not (tmp_path / "out").exists()


def test_longest_namespace_allowed_runs(tmp_path: Path) -> None:
    # The bound is tight: a run under the longest namespace allowed creates every node and service.
    namespace = "/" + "a" * (wire.NAMESPACE_MAX_LENGTH - 1)
    proc = tool("arm-experiment", "--engine", "composed", *RUN, "--namespace", namespace,
                "--output-dir", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "pid-periodic" / "metadata.yaml").is_file()


# -- too few open files ----------------------------------------------------------------------------


def test_open_file_limit_too_low_is_named(tmp_path: Path) -> None:
    # Before (ulimit -n 20): "composed graph exited with status 1 (see log): ...
    # PackageNotFoundError: No package metadata was found for rosbags".
    from arm_controller.limits import MIN_OPEN_FILES

    proc = tool("arm-experiment", "--engine", "composed", *RUN, "--output-dir", str(tmp_path / "out"), limit=(20, 20))
    one_line(proc, "arm-experiment", "the open-file limit is 20 (ulimit -n, hard limit 20)",
             f"needs at least {MIN_OPEN_FILES}")
    assert not (tmp_path / "out").exists()
    node = subprocess.run([str(BIN.parent / "lib" / "arm_controller" / "plant")], capture_output=True, text=True,
                          timeout=120, check=False,
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (20, 20)))
    one_line(node, "plant", "the open-file limit is 20")


def test_low_soft_open_file_limit_is_raised(tmp_path: Path) -> None:
    # A soft limit below the need, a hard limit above it: raised, and the run (its nodes inherit it) works.
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    proc = tool("arm-experiment", "--engine", "composed", *RUN, "--output-dir", str(tmp_path / "out"),
                limit=(20, hard))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "pid-periodic" / "metadata.yaml").is_file()


def test_emfile_names_the_limit() -> None:
    import errno

    from arm_controller.errors import describe_os_error

    text = describe_os_error(OSError(errno.EMFILE, os.strerror(errno.EMFILE), "/x"))
    assert text.startswith("/x: too many open files (this process may open ") and "ulimit -n" in text


# -- arm-tune's SQLite storage ---------------------------------------------------------------------


def _tune(capsys: pytest.CaptureFixture[str], out: Path, storage: str) -> tuple[int, str, float]:
    from arm_controller.cli.tune import main as tune_main

    start = time.perf_counter()
    code = tune_main(["--controller", "nftsmc", "--trials", "1", "--duration", "0.01", "--workers", "1",
                      "--storage", storage, "--out", str(out), "--no-progress"])
    return code, capsys.readouterr().err, time.perf_counter() - start


@pytest.mark.parametrize("storage", ["sqlite://", "sqlite:///:memory:", "sqlite:///file:x?mode=memory&uri=true"])
def test_in_memory_sqlite_storage_is_refused(storage: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    # Before: accepted (26 s of trials that no other driver sees and nothing can resume).
    code, err, seconds = _tune(capsys, tmp_path / "out", storage)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("arm-tune: parameter '--storage': ") and "an in-memory SQLite database" in err, err
    assert "cannot be shared" in err and "sqlite:///PATH" in err
    assert seconds < 5.0  # no retries


def test_read_only_sqlite_storage_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Before: "cannot open study ... (An exception is raised during the commit. This typically
    # happens due to invalid data in the commit, e.g. exceeding max length.)" after 28 s of retries.
    db = tmp_path / "readonly.db"
    assert _tune(capsys, tmp_path / "first", f"sqlite:///{db}")[0] == 0
    capsys.readouterr()
    if os.geteuid() == 0:  # root writes through file modes: make the file immutable instead
        if subprocess.run(["chattr", "+i", str(db)], capture_output=True, check=False).returncode != 0:
            pytest.skip("chattr +i is not supported here (root ignores file modes)")
    else:
        db.chmod(0o444)
    try:
        code, err, seconds = _tune(capsys, tmp_path / "second", f"sqlite:///{db}")
    finally:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(db)], check=False)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"arm-tune: parameter '--storage': {db}: cannot be written (")
    assert "must be writable" in err and "max length" not in err
    assert seconds < 5.0


# -- an interrupted bag with no step --------------------------------------------------------------


@pytest.mark.parametrize("steps", [0, 1])
def test_interrupted_bag_without_steps_names_its_status(steps: int, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    # Before: "no /controller_state messages (not a run recorded by arm_controller?)" (0 steps:
    # the recorder adds a topic with its first message) or "1 ... message(s); at least 2 needed".
    from bag_helpers import write_result_bag

    from arm_controller.bags.write import RunBagWriter
    from arm_controller.cli import plot as plot_cli
    from arm_controller.cli import replay as replay_cli
    from arm_controller.cli import score as score_cli
    from arm_controller.engines.experiment import load_controller, load_plant
    from arm_controller.engines.inprocess import run_inprocess
    from arm_controller.paths import config_dir
    from arm_controller.result import INTERRUPTED, RunStatus

    status = RunStatus(INTERRUPTED, 0.0, 100000, steps, detail="stopped by SIGINT", controller="pid",
                       trajectory="periodic", seed=0, duration_s=10.0)
    bag = tmp_path / "pid-periodic"
    if steps:
        plant = load_plant(config_dir(), {"duration": 1e-4})
        result = run_inprocess(plant, load_controller(config_dir(), "pid", {"trajectory": "periodic"}))
        assert result.steps == 1
        write_result_bag(bag, result, status=status)
    else:
        with RunBagWriter(bag) as writer:
            writer.set_status(status)
    words = (str(bag), f"interrupted at t = 0 s, {steps} of 100000 planned steps recorded: stopped by SIGINT",
             f"{steps} /controller_state message(s) in the bag; at least 2 needed")
    for prog, main, args in (("arm-score", score_cli.main, []), ("arm-score", score_cli.main, ["--partial"]),
                             ("arm-plot", plot_cli.main, ["--out", str(tmp_path / "fig"), "--partial"]),
                             ("arm-replay", replay_cli.main, ["--controller", "pid", "--partial"])):
        code = main([str(bag), *args])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"{prog}: ") and all(w in err for w in words), err


# -- arm-bag-recover of a bag still being recorded -------------------------------------------------


def test_recover_refuses_a_bag_still_being_recorded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Before: no warning; it "recovered" the chunks written so far while the recorder went on.
    from arm_controller.bags.write import RunBagWriter
    from arm_controller.cli.recover import main as recover_main

    bag = tmp_path / "pid-periodic"
    with RunBagWriter(bag) as writer:  # as the recorder holds it: open, messages written
        for k in range(3):
            writer.write_command(k * 100_000, ("joint1", "joint2"), (1.0, 2.0))
        code = recover_main([str(bag), str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"arm-bag-recover: {bag / 'pid-periodic.mcap'}: still being recorded "
                              f"(process {os.getpid()} has it open for writing); stop the recorder first"), err
        assert not (tmp_path / "out").exists()
    # Another program writing the file, without the lock: found in /proc.
    (mcap,) = bag.glob("*.mcap")
    holder = subprocess.Popen([sys.executable, "-c", f"import sys, time; f = open({str(mcap)!r}, 'ab'); "
                               "print('open', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "open"
        code = recover_main([str(bag), str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2 and f"still being recorded (process {holder.pid} has it open for writing)" in err, err
    finally:
        holder.kill()
        holder.wait()
    # The recorder gone (closed, killed: the kernel drops the lock), the bag is recovered.
    assert recover_main([str(bag), str(tmp_path / "out")]) == 0, capsys.readouterr().err


def test_recover_takes_the_bag_of_a_killed_recorder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from arm_controller.cli.recover import main as recover_main

    bag = tmp_path / "pid-periodic"
    code = ("import sys, time\nfrom pathlib import Path\nfrom arm_controller.bags.write import RunBagWriter\n"
            f"w = RunBagWriter(Path({str(bag)!r})).__enter__()\n"
            "for k in range(20000):\n    w.write_command(k * 100_000, ('joint1', 'joint2'), (1.0, 2.0))\n"
            "print('written', flush=True)\ntime.sleep(60)\n")
    writer = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert writer.stdout is not None and writer.stdout.readline().strip() == "written"
        assert recover_main([str(bag), str(tmp_path / "out")]) == 2
        assert f"still being recorded (process {writer.pid} has it open" in capsys.readouterr().err
    finally:
        writer.kill()  # SIGKILL: the kernel drops the lock
        writer.wait()
    assert recover_main([str(bag), str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert "/robot_joint_commands" in capsys.readouterr().out
