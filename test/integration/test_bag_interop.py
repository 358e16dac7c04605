"""A recorded bag as other tools see it: rosbag2's conventions, independent readers, Foxglove.

One short graph run (plant, controller and the real recorder node as processes) is
recorded; then

- its MCAP file has zstd chunks with CRCs, and each channel the metadata rosbag2's MCAP
  writer sets (``offered_qos_profiles``, ``topic_type_hash``), the hash being the one
  the installed ROS 2 type support carries (rosidl's ``share/<pkg>/msg/<Type>.json``);
- ``ros_distro`` is the distribution (``ROS_DISTRO``, else the installed rclpy's), not
  ``rosbags``, in ``metadata.yaml`` and in the MCAP ``rosbag2`` metadata record;
- Foxglove's ``mcap`` + ``mcap-ros2-support`` decode every message, and
  ``rosbags-convert`` writes an sqlite3 bag that holds the same messages;
- the Foxglove layout ``docs/foxglove/arm_controller.json`` refers only to topics and
  fields the bag has, and each law term it plots is selected by the name its label gives
  (through the layout's user script, which pairs ``term_names`` with ``terms``); its 3D
  panel shows the URDF of the bag's ``/robot_description`` posed by its ``/tf``, in a
  frame the bag's ``/tf`` has;
- the arm is in the bag: ``/robot_description`` is the URDF the plant ran, and the
  end effector that ``/tf`` (decoded by mcap-ros2-support) places is where Pinocchio's
  forward kinematics of the URDF puts it at the recorded ``/joint_states``, every /tf;
  ``python -m arm_controller.analysis.tf_frame`` draws one frame to a PNG and prints
  that same position.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from arm_controller import wire
from arm_controller.bags.write import RunBagWriter, ros_distro, run_typestore
from arm_controller.engines import budget
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.paths import config_dir
from arm_sim.links import rotation_matrix

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "arm_controller.json"
_PATH = re.compile(r"^(?P<topic>/[\w/]+)\.(?P<field>\w+)(?:\[(?P<index>\d+)\])?$")
# A term by name, from the layout's user script: /studio_script/controller_terms.terms[:]{name=='u_nn'}.j1
_TERM = re.compile(r"^(?P<topic>/studio_script/\w+)\.terms\[:\]\{name=='(?P<name>\w+)'\}\.j(?P<joint>[12])$")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag recorded by the recorder node of a short graph run (the proposed controller)."""
    plant = load_plant(config_dir(), {"duration": 0.3})
    controller = load_controller(config_dir(), "nftsmc_arbnn", {"trajectory": "periodic"})
    _, path = run_graph(plant, controller, tmp_path_factory.mktemp("interop"))
    return path


def test_the_disk_budget_covers_a_recorded_bag_and_is_not_stale(bag: Path) -> None:
    """budget.BAG_BYTES_PER_STEP against the bytes per step of a real bag (zstd chunks)."""
    steps = 3000  # 0.3 s of dt = 1e-4 s
    per_step = sum(p.stat().st_size for p in bag.iterdir()) / steps  # metadata and summary included: 417
    # Within the estimate with its margin, and not an estimate from before zstd (880).
    assert budget.BAG_BYTES_PER_STEP / 1.5 < per_step < budget.BAG_BYTES_PER_STEP * budget.MARGIN, per_step


def _mcap(bag: Path) -> Path:
    (path,) = bag.glob("*.mcap")
    return path


def _share(package: str) -> Path:
    """``share/<package>`` of the installed package: the ament index, else this venv (an ament prefix)."""
    try:
        return Path(get_package_share_directory(package))
    except (OSError, LookupError):  # AMENT_PREFIX_PATH unset: the wheels install into sys.prefix
        return Path(sys.prefix) / "share" / package


def _has_share(msgtype: str) -> bool:
    package, _, name = msgtype.split("/")
    return (_share(package) / "msg" / f"{name}.json").is_file()


def _installed_hash(msgtype: str) -> str:
    """The RIHS01 hash rosidl generated for ``msgtype`` in the installed type support."""
    package, _, name = msgtype.split("/")
    description = json.loads((_share(package) / "msg" / f"{name}.json").read_text())
    (found,) = [h["hash_string"] for h in description["type_hashes"] if h["type_name"] == msgtype]
    return str(found)


def test_the_joint_state_hash_is_the_installed_type_supports() -> None:
    installed = _installed_hash(wire.JOINT_STATE_TYPE)
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", installed)
    assert run_typestore().hash_rihs01(wire.JOINT_STATE_TYPE) == installed


def test_channels_carry_rosbag2s_metadata_and_chunks_are_zstd(bag: Path) -> None:
    with _mcap(bag).open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: c for c in summary.channels.values()}
        # no fault: no /diagnostics; the built-in reference: no /joint_trajectory; the arm: its two
        expected_topics = set(wire.RUN_TOPICS) - {wire.DIAGNOSTICS, *wire.REFERENCE_TOPICS}
        assert set(channels) == expected_topics | set(wire.ARM_TOPICS)
        for topic, channel in channels.items():
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}, topic
            msgtype = {**wire.RUN_TOPICS, **wire.ARM_TOPICS}[topic]
            # tf2_msgs has no wheel: without a ROS installation, the hash of the typestore's definition
            expected = _installed_hash(msgtype) if _has_share(msgtype) else run_typestore().hash_rihs01(msgtype)
            assert channel.metadata["topic_type_hash"] == expected, topic
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])  # rosbag2 v9 (Jazzy+) QoS YAML
            assert qos[0]["reliability"] == "reliable", topic
        assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert sum(c.compressed_size for c in summary.chunk_indexes) < 0.5 * sum(
            c.uncompressed_size for c in summary.chunk_indexes)
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    listed = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for info in (listed, yaml.safe_load(record.metadata["serialized_metadata"])):
        assert info["ros_distro"] == ros_distro() != "rosbags"
        hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
                  for t in info["topics_with_message_count"]}
        assert hashes == {t: c.metadata["topic_type_hash"] for t, c in channels.items()}
        assert (info["compression_format"], info["compression_mode"]) == ("", "")  # the storage's own


def test_ros_distro_comes_from_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DISTRO", "jazzy")
    with RunBagWriter(tmp_path / "b", compression="none") as writer:
        writer.write_command(0, ("joint1", "joint2"), (0.0, 0.0))
    assert yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["ros_distro"] == "jazzy"
    monkeypatch.delenv("ROS_DISTRO")
    assert ros_distro() == "kilted"  # the PyPI wheels: ros-rclpy 9.x, no ROS_DISTRO set


def test_mcap_ros2_support_decodes_every_message(bag: Path) -> None:
    listed = {t["topic_metadata"]["name"]: t["message_count"] for t in yaml.safe_load(
        (bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["topics_with_message_count"]}
    counts: Counter[str] = Counter()
    steps = []
    with _mcap(bag).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == wire.ROBOT_DESCRIPTION:  # no stamp: at the run's first message
                assert message.log_time == 0 and decoded.data.startswith("<?xml")
                continue
            stamp = (decoded.clock if channel.topic == wire.CLOCK else
                     decoded.transforms[0].header.stamp if channel.topic == wire.TF else decoded.header.stamp)
            assert stamp.sec * 1_000_000_000 + stamp.nanosec == message.log_time  # log time = the stamp
            if channel.topic == wire.CONTROLLER_STATE:
                steps.append(decoded.step)
                assert list(decoded.joint_names) == ["joint1", "joint2"]
                assert len(decoded.terms) == 2 * len(decoded.term_names)
    assert counts == listed and counts[wire.CONTROLLER_STATE] == 3000
    assert steps == list(range(3000))


def test_rosbags_convert_to_sqlite3_keeps_every_message(bag: Path, tmp_path: Path) -> None:
    converted = tmp_path / "converted"
    convert = Path(sys.executable).with_name("rosbags-convert")
    done = subprocess.run([str(convert), "--src", str(bag), "--dst", str(converted), "--dst-storage", "sqlite3"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert list(converted.glob("*.db3"))

    def messages(path: Path) -> list[tuple[str, int, bytes]]:
        with AnyReader([path]) as reader:
            return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]

    original = messages(bag)
    assert messages(converted) == original and len(original) > 9000


def _layout_paths() -> list[tuple[str, str]]:
    layout = json.loads(LAYOUT.read_text())
    out = []
    for panel_id, config in layout["configById"].items():
        assert panel_id.split("!")[0] in ("Plot", "3D"), panel_id
        out += [(p["value"], p["label"]) for p in config.get("paths", ())]
    return out


def test_the_foxglove_layout_plots_only_what_the_bag_has(bag: Path) -> None:
    first: dict[str, Any] = {}
    with _mcap(bag).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _s, channel, _m, decoded in reader.iter_decoded_messages():
            first.setdefault(channel.topic, decoded)
    paths = _layout_paths()
    (script,) = json.loads(LAYOUT.read_text())["userNodes"].values()
    source = script["sourceCode"]
    (inputs,) = re.findall(r'export const inputs = \["(/\w+)"\]', source)
    (output,) = re.findall(r'export const output = "(/studio_script/\w+)"', source)
    (fields,) = re.findall(r"const \{ ([\w, ]+) \} = event\.message", source)
    assert inputs in first and all(hasattr(first[inputs], f) for f in fields.split(", ")), fields
    state = first[inputs]
    # What the script computes: each name paired with its joints' values (term-major terms).
    named = {n: state.terms[i * len(state.joint_names):(i + 1) * len(state.joint_names)]
             for i, n in enumerate(state.term_names)}
    wanted = {"position", "reference_position", "effort", "nn_weight_norm"}
    assert wanted <= {_PATH.match(v)["field"] for v, _ in paths if _PATH.match(v)}  # type: ignore[index]
    plotted_terms = set()
    for value, label in paths:
        if term := _TERM.match(value):
            assert term["topic"] == output, value
            assert term["name"] in named, f"{value}: the law records no term {term['name']!r}"
            assert label == f"{term['name']} j{term['joint']}", (value, label)
            plotted_terms.add(term["name"])
            continue
        match = _PATH.match(value)
        assert match, f"{value}: not a topic.field[index] path"
        topic, name, index = match["topic"], match["field"], match["index"]
        assert topic in first, f"{value}: the bag has no {topic}"
        field = getattr(first[topic], name, None)
        assert field is not None, f"{value}: {wire.RUN_TOPICS[topic]} has no field {name!r}"
        if index is None:
            assert isinstance(field, float), value
            continue
        assert int(index) < len(field), f"{value}: {name} has {len(field)} values"
        assert name != "terms", f"{value}: a term by its index, not by its name"
    # The sliding surface and the effort's parts.
    assert {"sliding_surface", "u_eq", "u_nn", "u_tde", "u_r"} <= plotted_terms


TWO_LINK = Path(__file__).resolve().parents[2] / "urdf" / "two_link.urdf"


def _decoded(bag: Path, topics: set[str]) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in topics}
    with _mcap(bag).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        for _s, channel, message, decoded in reader.iter_decoded_messages(topics=sorted(topics)):
            out[channel.topic].append((message.log_time, decoded))
    return out


def _pinocchio_tip(q: list[float]) -> Any:
    """Where Pinocchio's forward kinematics of the URDF puts the tool link at ``q``."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(TWO_LINK))
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.array(q))
    return data.oMf[model.getFrameId("tool")].translation


def test_the_bags_tf_puts_the_end_effector_where_pinocchio_does(bag: Path) -> None:
    """/tf decoded by mcap-ros2-support, composed base_link -> tool, against pin.framesForwardKinematics."""

    found = _decoded(bag, {wire.TF, wire.JOINT_STATES, wire.ROBOT_DESCRIPTION})
    ((_, description),) = found[wire.ROBOT_DESCRIPTION]
    assert description.data == TWO_LINK.read_text()  # the URDF the plant ran
    states = {t: list(m.position) for t, m in found[wire.JOINT_STATES]}
    tfs = found[wire.TF]
    assert len(tfs) == 15  # 0.3 s at the recorder's default tf_rate, 50 per sim second
    assert [t for t, _ in tfs] == [k * 20_000_000 for k in range(15)]
    worst = 0.0
    for stamp, message in tfs:
        chain = {t.child_frame_id: t for t in message.transforms}
        assert {(t.header.frame_id, t.child_frame_id) for t in message.transforms} == {
            ("base_link", "link1"), ("link1", "link2"), ("link2", "tool")}
        pose_r, pose_p, link = np.eye(3), np.zeros(3), "tool"
        path = []
        while link in chain:
            path.append(chain[link])
            link = chain[link].header.frame_id
        for t in reversed(path):  # base_link first
            tr, qr = t.transform.translation, t.transform.rotation
            pose_p = pose_p + pose_r @ np.array([tr.x, tr.y, tr.z])
            pose_r = pose_r @ rotation_matrix(qr.x, qr.y, qr.z, qr.w)
        worst = max(worst, float(np.max(np.abs(pose_p - _pinocchio_tip(states[stamp])))))
    assert worst < 1e-12, worst
    moved = [states[t] for t, _ in tfs]
    assert moved[0] != moved[-1]  # the arm moves: the check is not of one pose


def test_tf_frame_draws_one_frame_to_a_png_and_prints_the_end_effector(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "frame.png"
    done = subprocess.run([sys.executable, "-m", "arm_controller.analysis.tf_frame", str(bag), "--time", "0.2",
                           "--out", str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    first = done.stdout.splitlines()[0]
    match = re.fullmatch(r"t = 0\.200 s: tool at x = (\S+), y = (\S+), z = (\S+) m in base_link \(3 transforms\); "
                         + re.escape(str(out)), first)
    assert match, first
    states = {t: list(m.position) for t, m in _decoded(bag, {wire.JOINT_STATES})[wire.JOINT_STATES]}
    tip = _pinocchio_tip(states[200_000_000])
    assert [float(v) for v in match.groups()] == pytest.approx(list(tip), abs=1e-4)  # printed to 4 decimals
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    missing = subprocess.run([sys.executable, "-m", "arm_controller.analysis.tf_frame", str(tmp_path / "none")],
                             capture_output=True, text=True, timeout=120, check=False)
    assert missing.returncode == 2 and missing.stderr.strip().count("\n") == 0 and "no such bag" in missing.stderr


def test_the_layouts_3d_panel_shows_the_bags_arm(bag: Path) -> None:
    """The 3D panel: the URDF layer reads the bag's /robot_description, poses come from /tf (the panel reads
    every TFMessage topic), and it follows a frame that /tf has. Its keys are foxglove-sdk's 3D panel schema."""
    import foxglove.layouts as fl

    layout = json.loads(LAYOUT.read_text())
    (panel,) = [k for k in layout["configById"] if k.startswith("3D!")]
    config = layout["configById"][panel]
    assert panel in json.dumps(layout["layout"])  # placed in the layout tree
    found = _decoded(bag, {wire.TF, wire.ROBOT_DESCRIPTION})
    frames = {f for _, m in found[wire.TF] for t in m.transforms for f in (t.header.frame_id, t.child_frame_id)}
    (urdf,) = [layer for layer in config["layers"].values() if layer["layerId"] == "foxglove.Urdf"]
    assert (urdf["sourceType"], urdf["topic"], urdf["controlMode"]) == ("topic", wire.ROBOT_DESCRIPTION, "transforms")
    assert found[wire.ROBOT_DESCRIPTION] and config["followTf"] in frames
    grid = config["layers"]["grid"]
    sdk = fl.ThreeDeeConfig(
        camera_state=fl.ThreeDeeCameraState(**{_snake(k): v for k, v in config["cameraState"].items()}),
        follow_mode=config["followMode"], follow_tf=config["followTf"], scene=fl.BaseRendererSceneSettings(),
        transforms={}, topics={},
        layers={"grid": fl.BaseRendererGridLayerSettings(**{_snake(k): v for k, v in grid.items() if k != "layerId"}),
                "arm": fl.BaseRendererUrdfLayerSettings(**{_snake(k): v for k, v in urdf.items() if k != "layerId"})})
    expected = json.loads(sdk.to_json())
    ours = {k: v for k, v in config.items() if k != "foxglovePanelTitle"}
    assert ours == expected, (ours, expected)


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)([A-Z])", r"_\1", name).lower()
