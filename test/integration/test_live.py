"""The Foxglove live view (arm_controller.nodes.live_node): a graph served over WebSocket.

A graph run with the live node (``run_graph(live=...)``, as ``arm-experiment --live``
starts it) is watched by a plain WebSocket client speaking Foxglove's WebSocket protocol
(serverInfo, advertise, subscribe, binary message data): it must see the channels
advertised, subscribe, and receive the run's CDR messages, decimated to the rate asked
for. foxglove-sdk's server (0.25 and later, 0.30.3 here) negotiates the subprotocol
``foxglove.sdk.v1`` and refuses a client that offers only the older name
``foxglove.websocket.v1`` (HTTP 400); the client offers both, as the Foxglove app does.
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import os
import re
import signal
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import websockets
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from graph_helpers import Graph, probe
from websockets.typing import Subprotocol

from arm_controller import wire
from arm_controller.bags.write import run_typestore
from arm_controller.cli import experiment
from arm_controller.cli.experiment import MAX_LIVE_RATE
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.live import LiveView
from arm_controller.nodes.live_node import DEFAULT_TOPICS, RUNS_CHANNEL
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import CONTROLLER_STATE, JOINT_STATE, decode
from arm_controller.wire.qos import DIAGNOSTICS_QOS
from arm_controller.wire.tf import decode_description
from arm_sim.params import ConfigError

TWO_LINK = Path(__file__).resolve().parents[2] / "urdf" / "two_link.urdf"
RATE = 40.0  # msg/s per lockstep topic asked of the live node
TOPICS = list(DEFAULT_TOPICS)  # /joint_states (the applied torque), /controller_state, /diagnostics
RUNS = ("pid-periodic", "pid-aperiodic")
_PORT = re.compile(r"live view on ws://127\.0\.0\.1:(\d+)")
SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
_MESSAGE_DATA = struct.Struct("<BIQ")  # opcode 0x01, subscription id, log time (ns), then the payload


class Watched:
    """What one client connection saw, in order: ("status", text), ("data", channel id, log time, payload)."""

    def __init__(self) -> None:
        self.infos: list[dict[str, Any]] = []
        self.channels: list[dict[str, Any]] = []
        self.events: list[tuple[Any, ...]] = []
        self.connections = 0


async def _connect(port: int, done: threading.Event) -> Any:
    """A connection to the live view on ``port`` as soon as it serves (tried every 5 ms), None if ``done`` first.

    Connecting before the server has announced the first run is what lets a test see it:
    the server tells each run's start only to the clients connected then."""
    while not done.is_set():
        try:
            return await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None)
        except OSError:
            await asyncio.sleep(0.005)
    return None


async def _watch(port: int, done: threading.Event, seen: Watched) -> None:
    """Connect once to ``port``, subscribe to every channel, record until ``done``."""
    ws = await _connect(port, done)
    if ws is None:
        return
    async with ws:
        seen.connections += 1
        assert ws.subprotocol == "foxglove.sdk.v1"
        subscribed = False
        while not done.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break  # the invocation ended: its server stopped
            if isinstance(frame, bytes):
                if frame[0] == 0x01:
                    _, sub, log_time = _MESSAGE_DATA.unpack_from(frame)
                    seen.events.append(("data", sub - 100, log_time, frame[_MESSAGE_DATA.size:]))
                continue
            message = json.loads(frame)
            if message["op"] == "serverInfo":
                seen.infos.append(message)
            elif message["op"] == "status":
                seen.events.append(("status", message["message"]))
            elif message["op"] == "advertise":
                seen.channels += message["channels"]
                if not subscribed and {c["topic"] for c in seen.channels} >= {*TOPICS, RUNS_CHANNEL}:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"] + 100, "channelId": c["id"]} for c in seen.channels]}))
                    subscribed = True


def _free_port() -> int:
    with socket.socket() as probe_socket:
        probe_socket.bind(("127.0.0.1", 0))
        return int(probe_socket.getsockname()[1])


def test_one_live_view_serves_every_run_of_an_invocation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """arm-experiment --live with two runs: one server, one client connection for both; each run
    announced; /joint_states forwarded by default; each run's messages decimated."""
    out = tmp_path / "runs"
    done = threading.Event()
    seen = Watched()
    port = _free_port()
    client = threading.Thread(target=lambda: asyncio.run(_watch(port, done, seen)), daemon=True)
    client.start()
    try:
        code = experiment.main(["--engine", "graph", "--controllers", "pid", "--trajectories", "periodic,aperiodic",
                                "--duration", "1.5", "--live", "--live-port", str(port), "--live-rate", str(RATE),
                                "--output-dir", str(out), "--no-progress", "--format", "json"])
    finally:
        done.set()
        client.join(timeout=10)
    err = capsys.readouterr().err
    assert code == 0, err
    assert "arm-experiment: live view on ws://127.0.0.1:" in err and "for all 2 run(s)" in err, err
    assert seen.connections == 1
    statuses = [e[1] for e in seen.events if e[0] == "status"]
    assert statuses == [f"run {i}: {name}" for i, name in enumerate(RUNS, 1)], statuses
    assert len(seen.infos) == 2 and seen.infos[0]["sessionId"] != seen.infos[1]["sessionId"]  # reset per run
    assert seen.infos[0]["name"] == "arm_controller"

    by_topic = {c["topic"]: c for c in seen.channels}
    assert set(by_topic) == {*TOPICS, *wire.ARM_TOPICS, RUNS_CHANNEL}
    store = run_typestore()
    for topic in (*TOPICS, *wire.ARM_TOPICS):
        channel, msgtype = by_topic[topic], {**wire.RUN_TOPICS, **wire.ARM_TOPICS}[topic]
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == ("cdr", msgtype, "ros2msg")
        assert channel["schema"] == store.generate_msgdef(msgtype, ros_version=2)[0]

    # The events of each run: those after its announcement.
    marks = [i for i, e in enumerate(seen.events) if e[0] == "status"] + [len(seen.events)]
    dt_ns = round(load_plant(config_dir(), {}).dt * 1e9)
    for run, (first, last) in zip(RUNS, itertools.pairwise(marks), strict=False):
        data = [e for e in seen.events[first:last] if e[0] == "data"]
        for topic, schema, names in ((wire.JOINT_STATES, JOINT_STATE, "name"),
                                     (wire.CONTROLLER_STATE, CONTROLLER_STATE, "joint_names")):
            messages = [(t, payload) for _, sub, t, payload in data if sub == by_topic[topic]["id"]]
            assert messages, f"{run}: no {topic} message reached the client"
            stamps = []
            for log_time, payload in messages:
                msg = decode(schema, payload)
                assert msg["stamp"] == log_time  # log time = the header stamp (sim time)
                assert tuple(msg[names]) == ("joint1", "joint2")
                stamps.append(log_time)
            assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps), (run, topic)
            if len(stamps) > 2:  # lockstep at >> RATE steps/s: on average the forwarded stamps skip many steps
                assert (stamps[-1] - stamps[0]) / dt_ns > 5 * (len(stamps) - 1), (run, topic, len(stamps))
        runs_log = [e for e in data if e[1] == by_topic[RUNS_CHANNEL]["id"]]
        assert len(runs_log) == 1 and run.encode() in runs_log[0][3], (run, runs_log)
        # The arm: its URDF, and with each forwarded state the transforms of its joints at that state.
        described = [payload for _, sub, _, payload in data if sub == by_topic[wire.ROBOT_DESCRIPTION]["id"]]
        assert described and decode_description(described[0]) == TWO_LINK.read_text(), run
        states = {t for _, sub, t, _ in data if sub == by_topic[wire.JOINT_STATES]["id"]}
        tfs = [(t, payload) for _, sub, t, payload in data if sub == by_topic[wire.TF]["id"]]
        assert tfs and {t for t, _ in tfs} <= states, (run, len(tfs), len(states))
        message = store.deserialize_cdr(tfs[-1][1], wire.TF_MESSAGE_TYPE)
        assert [(t.header.frame_id, t.child_frame_id) for t in message.transforms] == [
            ("base_link", "link1"), ("link1", "link2"), ("link2", "tool")]
    live_log = (out / "logs" / "live.log").read_text()
    assert live_log.count("live view left the run; forwarded") == 2, live_log
    assert "live view stopped after 2 run(s)" in live_log and "Traceback" not in live_log, live_log
    for run in RUNS:  # the run's own nodes and the live node's effective parameters, as for any node
        assert (out / "params" / f"{run}-live.yaml").exists()


def test_run_graph_alone_serves_its_run(tmp_path: Path) -> None:
    """run_graph(live={...}) without an invocation's view: a live session for that run alone."""
    plant = load_plant(config_dir(), {"duration": 1.0})
    controller = load_controller(config_dir(), "pid", {"trajectory": "periodic"})
    result, _bag = run_graph(plant, controller, tmp_path, live={"port": 0, "rate": RATE})
    assert result.steps == plant.steps
    live_log = (tmp_path / "logs" / "pid-periodic-live.log").read_text()
    assert _PORT.search(live_log) and "live view stopped after 1 run(s)" in live_log, live_log


@pytest.mark.parametrize(("argv", "message"), [
    (["--live", "--engine", "inprocess"], "parameter '--live': the inprocess engine runs no ROS graph"),
    (["--live", "--live-rate", "0"], "parameter '--live-rate': got 0.0; expected a float in (0, 10000]"),
    (["--live", "--live-port", "70000"], "parameter '--live-port': got 70000; expected an integer in [0, 65535]"),
    (["--live-rate", "50"], "given without --live; add --live"),
])
def test_bad_live_options_are_one_line_and_exit_2(argv: list[str], message: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert experiment.main([*argv, "--duration", "0.01", "--controllers", "pid", "--trajectories", "periodic"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


# -- a client that subscribes and never reads ----------------------------------------------

def _ws_frame(sock: socket.socket) -> tuple[int, bytes]:
    """One unmasked server frame from a raw socket: (opcode, payload)."""
    def exactly(n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError("the server closed the connection")
            data += chunk
        return data
    first, second = exactly(2)
    size = second & 0x7F
    if size == 126:
        size = int.from_bytes(exactly(2), "big")
    elif size == 127:
        size = int.from_bytes(exactly(8), "big")
    return first & 0x0F, exactly(size)


def _ws_send_text(sock: socket.socket, text: str) -> None:
    """A masked client text frame (RFC 6455 5.3: a client masks every frame)."""
    data = text.encode()
    mask = os.urandom(4)
    head = bytes([0x81]) + (bytes([0x80 | len(data)]) if len(data) < 126
                            else bytes([0x80 | 126]) + len(data).to_bytes(2, "big"))
    sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def _stalled_client(port: int) -> socket.socket:
    """Upgrade by hand, subscribe to every advertised channel, then read nothing more."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a small window
    sock.settimeout(10)
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                  "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    channels: list[dict[str, Any]] = []
    while not channels:
        opcode, payload = _ws_frame(sock)
        if opcode == 1 and json.loads(payload)["op"] == "advertise":
            channels = json.loads(payload)["channels"]
    _ws_send_text(sock, json.dumps({"op": "subscribe",
                                    "subscriptions": [{"id": c["id"], "channelId": c["id"]} for c in channels]}))
    return sock


def test_a_client_that_never_reads_neither_slows_the_node_nor_holds_up_its_stop(tmp_path: Path) -> None:
    """A big /diagnostics stream (forwarded whole) to a client that never reads: the node
    keeps forwarding (the client's bounded queue drops) and SIGINT ends it within 1 s."""
    message = DiagnosticArray(status=[DiagnosticStatus(name="load", message="x" * 300_000)])
    client: socket.socket | None = None
    with DomainLease() as lease, probe(lease) as source, Graph(tmp_path, lease) as graph:
        publisher = source.create_publisher(DiagnosticArray, wire.DIAGNOSTICS, DIAGNOSTICS_QOS)
        try:
            live = graph.start("live", {"port": 0, "rate": MAX_LIVE_RATE, "backlog": 16})
            port = int(graph.wait_log("live", r"live view on ws://127\.0\.0\.1:(\d+)").group(1))
            client = _stalled_client(port)
            # tens of MB offered: far more than the stalled socket holds (5 s: a loaded machine
            # forwarded 19 of them in 3 s, in the fresh-clone CI at ca1b38b)
            until = time.monotonic() + 5.0
            while time.monotonic() < until:
                publisher.publish(message)
                time.sleep(0.005)
            assert live.running(), graph.log("live")
            live.popen.send_signal(signal.SIGINT)
            signalled = time.monotonic()
            code = graph.wait_exit("live", timeout=10)
            stop_s = time.monotonic() - signalled
        finally:
            if client is not None:
                client.close()
    log = graph.log("live")
    assert code == 0, log
    assert "live view stopped; forwarded /joint_states 0, /controller_state 0, /diagnostics " in log, log
    forwarded = int(re.search(r"/diagnostics (\d+)", log.split("live view stopped", 1)[1]).group(1))
    assert forwarded > 20, log  # it kept forwarding while the client read nothing (> 6 MB)
    assert "a client that did not read was dropped after 0.5 s" in log, log  # the stall happened, and was cut
    assert stop_s < 1.0, f"the live node took {stop_s:.2f} s to end after SIGINT:\n{log}"


def test_a_live_port_in_use_is_one_line_and_exit_2_before_anything_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    out = tmp_path / "runs"
    try:
        code = experiment.main(["--controllers", "pid", "--trajectories", "periodic", "--duration", "0.3", "--live",
                                "--live-port", str(port), "--output-dir", str(out), "--no-progress"])
    finally:
        taken.close()
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.strip() == (f"arm-experiment: parameter '--live-port': cannot serve the live view on 127.0.0.1:{port}: "
                           "in use; choose another port (0: any free port)"), err
    assert not out.exists()  # no run directory, no bag: nothing started


def test_the_live_session_refuses_a_port_taken_after_the_check(tmp_path: Path) -> None:
    """The race the check cannot close: the session itself says the port is taken (ConfigError, exit 2)."""
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    try:
        with LiveView({"port": port}, tmp_path / "live.log") as view, pytest.raises(ConfigError) as caught:
            view.start()
        assert not view.running()
    finally:
        taken.close()
    assert caught.value.key == "--live-port" and f"cannot serve on 127.0.0.1:{port}" in str(caught.value)
