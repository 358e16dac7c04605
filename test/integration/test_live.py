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
from arm_controller.nodes.live_node import DEFAULT_TOPICS
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import CONTROLLER_STATE, JOINT_STATE, decode
from arm_controller.wire.qos import DIAGNOSTICS_QOS

RATE = 40.0  # msg/s per lockstep topic asked of the live node
TOPICS = [wire.JOINT_STATES, *DEFAULT_TOPICS]  # the defaults and the opt-in /joint_states
LISTEN_S = 2.0  # wall s the client counts messages
_PORT = re.compile(r"live view on ws://127\.0\.0\.1:(\d+)")
SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
_MESSAGE_DATA = struct.Struct("<BIQ")  # opcode 0x01, subscription id, log time (ns), then the payload


async def _watch(port: int) -> tuple[dict[str, Any], list[dict[str, Any]], dict[int, list[tuple[int, bytes]]]]:
    """serverInfo, the advertised channels, and the messages per channel id over LISTEN_S s."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        info: dict[str, Any] = {}
        channels: list[dict[str, Any]] = []
        while not info or len(channels) < len(TOPICS):
            frame = json.loads(await asyncio.wait_for(ws.recv(), timeout=10))
            if frame["op"] == "serverInfo":
                info = frame
            elif frame["op"] == "advertise":
                channels += frame["channels"]
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": c["id"] + 100, "channelId": c["id"]} for c in channels]}))
        got: dict[int, list[tuple[int, bytes]]] = {}
        deadline = time.monotonic() + LISTEN_S
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=left)
            except TimeoutError:
                break
            if isinstance(frame, bytes) and frame[0] == 0x01:
                _, sub, log_time = _MESSAGE_DATA.unpack_from(frame)
                got.setdefault(sub - 100, []).append((log_time, frame[_MESSAGE_DATA.size:]))
        return info, channels, got


def _port(log: Path, runner: threading.Thread, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and runner.is_alive():
        match = _PORT.search(log.read_text(errors="replace")) if log.exists() else None
        if match:
            return int(match.group(1))
        time.sleep(0.05)
    raise AssertionError(f"no live view port in {log}:\n{log.read_text() if log.exists() else '(no log)'}")


def test_live_view_serves_a_running_graph_over_websocket(tmp_path: Path) -> None:
    plant = load_plant(config_dir(), {"duration": 3.0})
    controller = load_controller(config_dir(), "nftsmc_arbnn", {"trajectory": "periodic"})
    outcome: dict[str, Any] = {}

    def run() -> None:
        try:
            outcome["run"] = run_graph(plant, controller, tmp_path, live={"port": 0, "rate": RATE, "topics": TOPICS})
        except BaseException as exc:  # handed to the test thread
            outcome["error"] = exc

    runner = threading.Thread(target=run, daemon=True)
    runner.start()
    port = _port(tmp_path / "logs" / "nftsmc_arbnn-periodic-live.log", runner)
    info, channels, got = asyncio.run(_watch(port))
    runner.join(timeout=240)
    assert not runner.is_alive(), "the graph run did not end"
    assert "error" not in outcome, outcome.get("error")
    result, _bag = outcome["run"]
    assert result.steps == plant.steps  # the run itself is whole: the live view took nothing from it

    assert info["name"] == "arm_controller"
    by_topic = {c["topic"]: c for c in channels}
    assert set(by_topic) == set(TOPICS)
    store = run_typestore()
    for topic, channel in by_topic.items():
        msgtype = wire.RUN_TOPICS[topic]
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == ("cdr", msgtype, "ros2msg")
        assert channel["schema"] == store.generate_msgdef(msgtype, ros_version=2)[0]

    for topic, schema, names in ((wire.JOINT_STATES, JOINT_STATE, "name"),
                                 (wire.CONTROLLER_STATE, CONTROLLER_STATE, "joint_names")):
        messages = got.get(by_topic[topic]["id"], [])
        assert messages, f"no {topic} message reached the client"
        # Decimated: at most one per 1/RATE s of wall time (the live node polls at RATE).
        assert len(messages) <= RATE * LISTEN_S + 2, (topic, len(messages))
        stamps = []
        for log_time, payload in messages:
            msg = decode(schema, payload)
            assert msg["stamp"] == log_time  # log time = the header stamp (sim time)
            assert tuple(msg[names]) == ("joint1", "joint2")
            stamps.append(log_time)
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        if len(stamps) > 2:  # lockstep at >> RATE steps/s: on average the forwarded stamps skip many steps
            steps_spanned = (stamps[-1] - stamps[0]) / round(plant.dt * 1e9)
            assert steps_spanned > 5 * (len(stamps) - 1), (steps_spanned, len(stamps))
    live_log = (tmp_path / "logs" / "nftsmc_arbnn-periodic-live.log").read_text()
    assert "live view stopped; forwarded" in live_log and "Traceback" not in live_log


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
    message = DiagnosticArray(status=[DiagnosticStatus(name="load", message="x" * 60_000)])
    client: socket.socket | None = None
    with DomainLease() as lease, probe(lease) as source, Graph(tmp_path, lease) as graph:
        publisher = source.create_publisher(DiagnosticArray, wire.DIAGNOSTICS, DIAGNOSTICS_QOS)
        try:
            live = graph.start("live", {"port": 0, "rate": MAX_LIVE_RATE, "backlog": 16})
            port = int(graph.wait_log("live", r"live view on ws://127\.0\.0\.1:(\d+)").group(1))
            client = _stalled_client(port)
            until = time.monotonic() + 3.0  # ~12 MB/s offered: far more than the stalled socket holds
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
    assert "live view stopped; forwarded /controller_state 0, /diagnostics " in log, log
    forwarded = int(re.search(r"/diagnostics (\d+)", log.split("live view stopped", 1)[1]).group(1))
    assert forwarded > 100, log  # it kept forwarding while the client read nothing
    assert stop_s < 1.0, f"the live node took {stop_s:.2f} s to end after SIGINT:\n{log}"
