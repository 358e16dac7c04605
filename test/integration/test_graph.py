"""Tests of the graph engine: plant, controller and recorder as separate ROS 2 processes.

Every graph here lives on a domain of its own (a :class:`DomainLease`: run_graph takes
one per run, the tests that start nodes themselves take theirs), every process is
bounded by a timeout and ended by its PID (:class:`ManagedProcess`), and runs are short
(0.2 s of simulated time = 2000 lockstep steps).

The graph runs are made once per module (``graph_runs``) and shared by the tests that
only read their bags.
"""

from __future__ import annotations

import dataclasses
import hashlib
import shutil
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from graph_helpers import output_lines, probe
from rosbags.highlevel import AnyReader

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.score import score_bag
from arm_controller.bags.read import BagError, read_run, run_topic_names
from arm_controller.controllers.registry import controller_types
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.processes import ManagedProcess
from arm_controller.nodes.recorder_node import RecorderConfig
from arm_controller.paths import config_dir
from arm_controller.result import RunResult
from arm_controller.wire import ARM_TOPICS, CLOCK, EXIT_BAD_INPUT, EXIT_TIMEOUT, LOCKSTEP_TOPICS, ROBOT_DESCRIPTION, TF

PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")  # the paper's four (plugins may add more)
DURATION = 0.2  # s of simulated time: 2000 steps at dt = 1e-4 s
CLOCK_PERIOD_STEPS = 10
ALL_TOPICS = (*LOCKSTEP_TOPICS, CLOCK, *ARM_TOPICS)  # the arm: /robot_description and /tf (docs/arms.md)
TF_PER_S = RecorderConfig().tf_rate  # the recorder's default: /tf messages per simulated second
PROCESS_TIMEOUT = 60.0  # wall s for any single node process started by a test
PLANT_MODULE = "arm_controller.nodes.plant_node"
CONTROLLER_MODULE = "arm_controller.nodes.controller_node"
REPO = Path(__file__).resolve().parents[2]


def _source_digest() -> str:
    """Hash of the Python sources the node processes import when they start."""
    digest = hashlib.sha256()
    for package in ("arm_controller", "arm_sim"):
        for path in sorted((REPO / package).rglob("*.py")):
            digest.update(path.read_bytes())
    return digest.hexdigest()


SOURCES_AT_IMPORT = _source_digest()  # what this process (the in-process engine) runs


@dataclasses.dataclass
class GraphRun:
    """One graph run and the in-process run with the same configuration."""

    result: RunResult
    bag: Path
    inprocess: RunResult
    steps: int
    dt_ns: int
    sources: str  # _source_digest() when the graph started

    def note(self, other: GraphRun | None = None) -> str:
        """Why samples may differ although the code is deterministic: the code changed."""
        if self.sources != (other.sources if other is not None else SOURCES_AT_IMPORT):
            return " (NOTE: arm_controller/arm_sim sources changed between the two runs; rerun)"
        return ""


def _configs(controller_type: str) -> tuple[Any, Any]:
    plant = load_plant(config_dir(), {"duration": DURATION})
    controller = load_controller(config_dir(), controller_type, {})
    return plant, controller


@pytest.fixture(scope="module")
def graph_runs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., GraphRun]:
    """``get(controller_type, tag="a")``: the (cached) graph run of that controller."""
    cache: dict[tuple[str, str], GraphRun] = {}
    inprocess: dict[str, RunResult] = {}

    def get(controller_type: str, tag: str = "a") -> GraphRun:
        key = (controller_type, tag)
        if key not in cache:
            plant, controller = _configs(controller_type)
            out = tmp_path_factory.mktemp(f"graph-{controller_type}-{tag}")
            sources = _source_digest()
            result, bag = run_graph(plant, controller, out, clock_period_steps=CLOCK_PERIOD_STEPS)
            if controller_type not in inprocess:
                inprocess[controller_type] = run_inprocess(plant, controller)
            cache[key] = GraphRun(result, bag, inprocess[controller_type], plant.steps, plant.dt_ns, sources)
        return cache[key]

    return get


def _read_bag(bag: Path) -> dict[str, list[tuple[int, Any, bytes]]]:
    """(log time, deserialized message, raw CDR) per topic, with rosbags directly."""
    out: dict[str, list[tuple[int, Any, bytes]]] = {}
    with AnyReader([bag]) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype), bytes(raw)))
    return out


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp if hasattr(msg, "header") else msg.clock
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _plain(value: Any) -> Any:
    """A comparable, bit-exact form of a deserialized message (floats by their bytes)."""
    if isinstance(value, np.ndarray):
        return ("ndarray", value.dtype.str, value.shape, value.tobytes())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return tuple((f.name, _plain(getattr(value, f.name))) for f in dataclasses.fields(value))
    if isinstance(value, list | tuple):
        return tuple(_plain(v) for v in value)
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    return value


def _run_node(
    module: str, ros_args: list[str], env: dict[str, str], timeout: float = PROCESS_TIMEOUT
) -> tuple[int, str, str]:
    """Run a node module to its end (bounded); return (exit status, stdout, stderr)."""
    cmd = [sys.executable, "-m", module, "--ros-args", *ros_args]
    with ManagedProcess(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        try:
            out, err = proc.popen.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{module} {' '.join(ros_args)} did not exit within {timeout:g} s")
        code = proc.popen.returncode
    return code, out.decode(errors="replace"), err.decode(errors="replace")


# -- graph == in-process ------------------------------------------------------------------


def _assert_bit_identical(graph: RunResult, ref: RunResult, steps: int, note: str = "") -> None:
    """Every sample of the graph run equals the in-process run's, to the bit."""
    assert graph.steps == ref.steps == steps
    assert graph.controller == ref.controller
    assert np.array_equal(graph.time, ref.time)
    assert set(graph.signals) == set(ref.signals)
    for name in ref.signals:
        assert graph.signals[name].shape == ref.signals[name].shape == (steps, 2), name
        assert np.array_equal(graph.signals[name], ref.signals[name]), f"{ref.controller}: {name} differs{note}"
    assert np.array_equal(graph.nn_weight_norm, ref.nn_weight_norm), note


@pytest.mark.parametrize("controller_type", PAPER_LAWS)
def test_graph_samples_bit_identical_to_inprocess(graph_runs: Callable[..., GraphRun], controller_type: str) -> None:
    run = graph_runs(controller_type)
    assert run.result.controller == controller_type
    _assert_bit_identical(run.result, run.inprocess, round(DURATION * 1e9 / run.dt_ns), run.note())
    assert run.steps == run.result.steps


def test_two_arms_under_two_namespaces_on_one_domain_at_once(tmp_path: Path) -> None:
    """Two whole graphs (6 processes) at once on ONE domain, under /arm1 and /arm2, each with its
    own law: each bag holds its namespace's topics, bit-identical to the in-process engine."""
    arms = {"/arm1": "pid", "/arm2": "nftsmc_arbnn"}
    configs = {ns: _configs(law) for ns, law in arms.items()}
    runs: dict[str, tuple[RunResult, Path]] = {}
    spans: dict[str, tuple[float, float]] = {}
    errors: list[BaseException] = []

    def run(ns: str, lease: DomainLease) -> None:
        started = time.monotonic()
        try:
            runs[ns] = run_graph(*configs[ns], tmp_path / ns.strip("/"), clock_period_steps=CLOCK_PERIOD_STEPS,
                                 namespace=ns, lease=lease, peers=[other for other in arms if other != ns])
        except BaseException as exc:  # re-raised in the test's thread
            errors.append(exc)
        spans[ns] = (started, time.monotonic())

    with DomainLease() as lease:
        threads = [threading.Thread(target=run, args=(ns, lease)) for ns in arms]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=2 * PROCESS_TIMEOUT)
        assert not any(thread.is_alive() for thread in threads), "a graph did not finish"
    if errors:
        raise errors[0]
    assert max(s for s, _ in spans.values()) < min(e for _, e in spans.values()), "the two graphs did not overlap"
    for ns, (result, bag) in runs.items():
        plant, controller = configs[ns]
        ref = run_inprocess(plant, controller)
        _assert_bit_identical(result, ref, plant.steps, f" ({ns})")
        topics = set(_read_bag(bag))
        # The lockstep topics under the namespace; the shared domain's /clock moved into it too.
        arm = {f"{ns}{ROBOT_DESCRIPTION}", TF}  # its plant's description; /tf is absolute, as tf2 has it
        assert topics == {f"{ns}{t}" for t in LOCKSTEP_TOPICS} | {f"{ns}{CLOCK}"} | arm, topics
        params = yaml.safe_load((bag.parent / "params" / f"{bag.name}-plant.yaml").read_text())
        assert list(params) == [f"{ns}/plant"]
        assert set(params[f"{ns}/plant"]["ros__parameters"]["graph_nodes"].split(",")) == {
            f"{n}/{node}" for n in arms for node in ("plant", "controller", "recorder")}
        # arm-score reads the namespaced bag: the in-process scores, its run named from its content.
        summary, _ = score_bag(bag)
        assert (summary.controller, summary.trajectory, summary.scores) == (arms[ns], "periodic", score_run(ref))


def test_same_seed_gives_same_bag_contents(graph_runs: Callable[..., GraphRun], record_property: Any) -> None:
    # Right after the first run of nftsmc_arbnn (test order), so that the sources others may
    # be editing are unlikely to change in between; run.note() says when they did.
    run_a, run_b = graph_runs("nftsmc_arbnn", "a"), graph_runs("nftsmc_arbnn", "b")
    first, second = _read_bag(run_a.bag), _read_bag(run_b.bag)
    assert set(first) == set(second) == set(ALL_TOPICS)
    raw_identical = {}
    for topic in ALL_TOPICS:
        a, b = first[topic], second[topic]
        assert len(a) == len(b), topic
        assert [t for t, _, _ in a] == [t for t, _, _ in b], topic
        for k, ((_, ma, _), (_, mb, _)) in enumerate(zip(a, b, strict=True)):
            assert _plain(ma) == _plain(mb), f"{topic}: message {k} differs{run_a.note(run_b)}"
        raw_identical[topic] = sum(ra == rb for (_, _, ra), (_, _, rb) in zip(a, b, strict=True)) / len(a)
    # Raw CDR may differ in padding bytes (Fast DDS leaves stale memory there): reported, not asserted.
    record_property("raw_cdr_identical_fraction", raw_identical)
    print(f"fraction of raw CDR messages identical between the two runs: {raw_identical}")


@pytest.mark.parametrize("controller_type", PAPER_LAWS)
def test_bag_scores_equal_inprocess_scores(graph_runs: Callable[..., GraphRun], controller_type: str) -> None:
    run = graph_runs(controller_type)
    assert score_run(read_run(run.bag)) == score_run(run.inprocess)


# -- what the bag holds ----------------------------------------------------------------------


@pytest.mark.parametrize("controller_type", PAPER_LAWS)
def test_bag_message_counts_and_stamps(graph_runs: Callable[..., GraphRun], controller_type: str) -> None:
    run = graph_runs(controller_type)
    msgs = _read_bag(run.bag)
    assert set(msgs) == set(ALL_TOPICS)
    expected = np.arange(run.steps, dtype=np.int64) * run.dt_ns
    for topic in LOCKSTEP_TOPICS:
        entries = msgs[topic]
        assert len(entries) == run.steps, topic
        log_times = np.array([t for t, _, _ in entries], dtype=np.int64)
        stamps = np.array([_stamp_ns(m) for _, m, _ in entries], dtype=np.int64)
        assert np.array_equal(log_times, stamps), f"{topic}: log time is not the header stamp"
        assert np.all(np.diff(stamps) == run.dt_ns), f"{topic}: gaps or repeats"
        assert np.array_equal(stamps, expected), topic
    # One command per state: the same stamps, one each (both strictly increasing above).
    states = [_stamp_ns(m) for _, m, _ in msgs["/joint_states"]]
    commands = [_stamp_ns(m) for _, m, _ in msgs["/robot_joint_commands"]]
    assert commands == states
    clocks = [_stamp_ns(m) for _, m, _ in msgs["/clock"]]
    assert len(clocks) == run.steps // CLOCK_PERIOD_STEPS
    assert clocks == [k * run.dt_ns for k in range(0, run.steps, CLOCK_PERIOD_STEPS)]
    assert [t for t, _, _ in msgs["/clock"]] == clocks
    # The controller's internals agree with what went over the command topic.
    for (_, cmd, _), (_, st, _) in zip(msgs["/robot_joint_commands"], msgs["/controller_state"], strict=True):
        assert np.array_equal(cmd.effort, st.effort)
        assert st.controller_type == controller_type


def test_bag_metadata(graph_runs: Callable[..., GraphRun]) -> None:
    run = graph_runs("nftsmc_arbnn")
    meta_file = run.bag / "metadata.yaml"
    assert meta_file.is_file()
    info = yaml.safe_load(meta_file.read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    assert [Path(p).suffix for p in info["relative_file_paths"]] == [".mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == set(ALL_TOPICS)
    for name, entry in topics.items():
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr", name
        profiles = meta["offered_qos_profiles"]
        assert isinstance(profiles, list) and profiles, f"{name}: no offered QoS profiles"
        assert all(p["reliability"] == "reliable" for p in profiles), name
        assert str(meta["type_description_hash"]).startswith("RIHS01_"), name
        assert len(meta["type_description_hash"]) == len("RIHS01_") + 64, name
    assert topics["/controller_state"]["topic_metadata"]["type"] == "arm_msgs/msg/ControllerState"
    for topic in LOCKSTEP_TOPICS:
        assert topics[topic]["message_count"] == run.steps
    assert topics[TF]["message_count"] == round(DURATION * TF_PER_S) and topics[ROBOT_DESCRIPTION]["message_count"] == 1
    assert info["message_count"] == 3 * run.steps + run.steps // CLOCK_PERIOD_STEPS + round(DURATION * TF_PER_S) + 1


def test_bag_readable_with_mcap_package(graph_runs: Callable[..., GraphRun]) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    run = graph_runs("nftsmc_arbnn")
    (mcap_file,) = run.bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(ALL_TOPICS)
        for channel in channels.values():
            assert channel.message_encoding == "cdr"
            assert summary.schemas[channel.schema_id].encoding == "ros2msg"
        counts = {channels_id_topic: 0 for channels_id_topic in ALL_TOPICS}
        positions = []
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == "/controller_state":
                assert message.log_time == _stamp_ns(decoded)
                positions.append(tuple(decoded.position))
    assert counts == {**dict.fromkeys(LOCKSTEP_TOPICS, run.steps), "/clock": run.steps // CLOCK_PERIOD_STEPS,
                      ROBOT_DESCRIPTION: 1, TF: round(DURATION * TF_PER_S)}
    assert np.array_equal(np.array(positions), run.inprocess.signals["position"])


# -- parameters --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "ros_args", "names"),
    [
        (PLANT_MODULE, ["-p", "m1:=-1.0"], ["'m1'", "-1.0", "(0, inf)"]),
        (CONTROLLER_MODULE, ["-p", "controller_type:=nosuch"], ["'controller_type'", "nosuch", *controller_types()]),
        (
            CONTROLLER_MODULE,
            ["-p", "controller_type:=nftsmc", "-p", "alpha:=1.1"],
            ["'alpha'", "1.1", "alpha > p/l"],
        ),
    ],
    ids=["plant-m1", "controller-type", "controller-alpha"],
)
def test_bad_parameter_exits_2_with_one_line(module: str, ros_args: list[str], names: list[str]) -> None:
    with DomainLease() as lease:
        code, out, err = _run_node(module, ros_args, lease.env())
    lines = output_lines(out + err)
    assert code == EXIT_BAD_INPUT, (code, lines)
    assert len(lines) == 1, lines
    for name in names:
        assert name in lines[0], (name, lines[0])
    assert "Traceback" not in err


def test_controller_refuses_invalid_parameter_at_runtime(tmp_path: Path) -> None:
    """A running controller refuses alpha = 1.0 (< p/l) over /controller/set_parameters."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    log = tmp_path / "controller.log"
    cmd = [sys.executable, "-m", CONTROLLER_MODULE, "--ros-args", "-p", "controller_type:=nftsmc"]
    with DomainLease() as lease, ManagedProcess(cmd, env=lease.env(), stdout=log, stderr=log) as proc:
        with probe(lease) as node:
            set_client = node.create_client(SetParameters, "/controller/set_parameters")
            get_client = node.create_client(GetParameters, "/controller/get_parameters")

            def services_ready() -> bool:
                assert proc.running(), f"controller exited with {proc.returncode}: {log.read_text()}"
                return bool(set_client.service_is_ready() and get_client.service_is_ready())

            node.spin_until(services_ready, PROCESS_TIMEOUT, "the /controller parameter services")

            def call(client: Any, request: Any) -> Any:
                return node.call(client, request, 20.0)

            def get_alpha() -> float:
                (value,) = call(get_client, GetParameters.Request(names=["alpha"])).values
                return float(value.double_value)

            def set_alpha(alpha: float) -> Any:
                value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=alpha)
                response = call(set_client, SetParameters.Request(parameters=[Parameter(name="alpha", value=value)]))
                (result,) = response.results
                return result

            before = get_alpha()
            refused = set_alpha(1.0)
            assert not refused.successful
            assert "alpha" in refused.reason and "p/l" in refused.reason, refused.reason
            assert get_alpha() == before
            accepted = set_alpha(1.6)  # a valid value is taken (the law restarts with it)
            assert accepted.successful, accepted.reason
            assert get_alpha() == 1.6
            assert proc.running()
        assert proc.stop() == 0
    assert "refused: " in log.read_text()


# -- failures of the graph ------------------------------------------------------------------------


def test_plant_without_controller_exits_3() -> None:
    with DomainLease() as lease:
        started = time.monotonic()
        code, out, err = _run_node(PLANT_MODULE, ["-p", "startup_timeout:=1.0", "-p", "duration:=0.1"], lease.env())
        elapsed = time.monotonic() - started
    assert code == EXIT_TIMEOUT, (code, out, err)
    assert elapsed < 20.0
    errors = [line for line in (out + err).splitlines() if "run aborted" in line]
    assert len(errors) == 1, out + err
    assert "no controller after 1 s" in errors[0]


def test_run_graph_with_dying_controller_raises(tmp_path: Path) -> None:
    plant, controller = _configs("nftsmc")
    bad = dataclasses.replace(controller, alpha=1.1)  # replace() skips the checks; the node does not
    started = time.monotonic()
    with pytest.raises(RunFailed) as excinfo:
        run_graph(plant, bad, tmp_path / "out")
    message = str(excinfo.value)
    assert "nftsmc-periodic" in message
    assert "controller exited early with status 2" in message
    assert "alpha" in message
    assert time.monotonic() - started < 30.0


# -- reading bags back ---------------------------------------------------------------------------


def _assert_one_line_bag_error(path: Path, excinfo: pytest.ExceptionInfo[BagError]) -> str:
    message = str(excinfo.value)
    assert str(path) in message
    assert "\n" not in message
    # No chained traceback from deep inside rosbags: nothing would be printed above ours.
    exc = excinfo.value
    assert exc.__cause__ is None and (exc.__context__ is None or exc.__suppress_context__)
    return message


def test_a_bag_is_read_under_its_one_namespace() -> None:
    names = run_topic_names(["/arm/joint_states", "/clock", "/arm/controller_state", "/rosout"], "b")
    assert names == {"/arm/joint_states": "/joint_states", "/clock": "/clock",
                     "/arm/controller_state": "/controller_state"}
    with pytest.raises(BagError, match=r"^b: the run's topics are under 2 namespaces \(/, /arm\)"):
        run_topic_names(["/joint_states", "/arm/controller_state"], "b")


def test_read_run_missing_path(tmp_path: Path) -> None:
    path = tmp_path / "nosuch"
    with pytest.raises(BagError) as excinfo:
        read_run(path)
    assert "no such bag" in _assert_one_line_bag_error(path, excinfo)


def test_read_run_empty_directory(tmp_path: Path) -> None:
    path = tmp_path / "empty"
    path.mkdir()
    with pytest.raises(BagError) as excinfo:
        read_run(path)
    _assert_one_line_bag_error(path, excinfo)


def test_read_run_truncated_mcap(graph_runs: Callable[..., GraphRun], tmp_path: Path) -> None:
    bag = tmp_path / "truncated"
    shutil.copytree(graph_runs("nftsmc_arbnn").bag, bag)
    (mcap_file,) = bag.glob("*.mcap")
    size = mcap_file.stat().st_size
    with mcap_file.open("r+b") as stream:
        stream.truncate(size // 2)
    with pytest.raises(BagError) as excinfo:
        read_run(bag)
    message = _assert_one_line_bag_error(bag, excinfo)
    print(f"truncated bag: {message}")
