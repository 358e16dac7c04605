"""The live session of one ``arm-experiment --live`` invocation: one Foxglove server, a ``live`` node per run.

Started by :class:`arm_controller.engines.live.LiveView` with ``--control-fd N``, the
session's end of a control socket; it does what the tool asks there, in turn:

* ``serve`` (the live node's parameters): start the :class:`~arm_controller.nodes.live_node.LiveServer`
  and answer the port it serves, or the one-line reason it cannot (a port in use);
* ``join`` (run name, ROS domain id, the run's ``live`` parameter file and rcl
  arguments, and the run's lease lock socket alongside): an rclpy context of its own on
  that domain, a :class:`~arm_controller.nodes.live_node.LiveNode` forwarding into the
  server, the run announced to the clients; then spin it until the next request;
* ``leave``: close that node, shut its context down, close the lock socket, answer.

EOF on the control socket (the tool closed it or died), SIGINT, SIGTERM or the tool's
death end the session: the current run's node is closed, the server stopped within
:data:`~arm_controller.nodes.live_node.STOP_WAIT` s whatever its clients do, exit 0.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from arm_controller.engines.live import receive, send
from arm_controller.nodes import ros_params
from arm_controller.nodes.live_node import LiveConfig, LiveNode, LiveServer, exit_now
from arm_controller.nodes.runtime import SPIN_SLICE, StopFlag, close_nodes, init_error, spin_while
from arm_controller.wire import EXIT_BAD_INPUT
from arm_sim import params
from arm_sim.params import ConfigError


def _say(text: str) -> None:
    print(f"[live] {text}", file=sys.stderr, flush=True)


def _readable(sock: socket.socket, timeout: float) -> bool:
    return bool(select.select([sock], [], [], timeout)[0])


def serve(control: socket.socket, stop: StopFlag) -> int:
    """Answer the tool's requests until EOF or a stop; the exit status."""
    try:
        request, _ = receive(control, 60.0)
    except TimeoutError:
        return EXIT_BAD_INPUT
    if request is None or request.get("op") != "serve":
        return EXIT_BAD_INPUT
    try:
        config = params.parse(LiveConfig, request.get("params", {}), "node 'live'")
        server = LiveServer(config)
    except ConfigError as exc:
        send(control, {"op": "error", "message": str(exc)})
        return EXIT_BAD_INPUT
    started = time.monotonic()
    _say(f"live view on ws://{config.host}:{server.port} (Foxglove: Open connection) for every run of this "
         f"invocation: {', '.join(config.topics)}, lockstep topics at most {config.rate:g} msg/s each")
    send(control, {"op": "serving", "port": server.port})
    runs = 0
    try:
        while not stop.requested:
            if not _readable(control, SPIN_SLICE):
                continue
            request, fds = receive(control, 0)
            if request is None:
                break  # the tool closed its end, or is gone
            if request.get("op") == "join":
                runs += _run(control, server, request, fds, stop)
            else:
                for fd in fds:
                    os.close(fd)
                send(control, {"op": "error", "message": f"unexpected request {request.get('op')!r}"})
    finally:
        drained = server.stop()
        _say(f"live view stopped after {runs} run(s) in {time.monotonic() - started:.1f} s"
             + ("" if drained else "; a client that did not read was dropped"))
    return 0


def _run(control: socket.socket, server: LiveServer, request: dict[str, Any], fds: list[int],
         stop: StopFlag) -> int:
    """Serve one run until the tool asks to leave (or the session stops); 1 when it was joined."""
    context = Context()
    node: LiveNode | None = None
    try:
        args = ["live", "--ros-args", *request.get("ros_args", []), "--params-file", str(request["params_file"])]
        rclpy.init(context=context, domain_id=int(request["domain_id"]), args=args,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = LiveNode(server=server, context=context)
        ros_params.refuse_undeclared(node)
    except (ConfigError, ParameterException, InvalidParameterTypeException, RCLError) as exc:
        message = init_error(exc) if isinstance(exc, RCLError) else str(exc)
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
        for fd in fds:
            os.close(fd)
        send(control, {"op": "error", "message": message})
        return 0
    server.announce(str(request.get("run", "")))
    send(control, {"op": "joined"})
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    try:
        spin_while(executor, node, lambda: context.ok() and not stop.requested and not _readable(control, 0))
    finally:
        close_nodes([node], stop)
        executor.shutdown(timeout_sec=0.5)
        context.try_shutdown()
        for fd in fds:  # the run's lease lock: the domain is free again once the tool's copy closes too
            os.close(fd)
    if not stop.requested:
        leave, extra = receive(control, 0)
        for fd in extra:
            os.close(fd)
        if leave is not None:
            send(control, {"op": "left"})
    return 1


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_controller.nodes.live_session --control-fd N`` (started by LiveView)."""
    parser = argparse.ArgumentParser(prog="live_session", description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--control-fd", type=int, required=True)
    args = parser.parse_args(argv)
    control = socket.socket(fileno=args.control_fd)
    stop = StopFlag()
    with stop.installed():
        try:
            code = serve(control, stop)
        except (BrokenPipeError, ConnectionResetError):
            code = 0  # the tool is gone
        finally:
            control.close()
    if argv is None:
        exit_now(code)
    return code


if __name__ == "__main__":
    main()
