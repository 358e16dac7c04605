"""The one spin loop every node uses, and start-up error handling.

rclpy's EventsExecutor busy-loops and ignores signals when spun without a timeout
(docs/ros2-from-pypi.md), so every node is spun with a timeout (:func:`spin_while`) in a
loop that also checks ``rclpy.ok()`` and the node's own ``done`` flag. SIGINT, SIGTERM
and SIGHUP set a flag that ends the loop within one slice (0.1 s), so the node's
``close()`` (closing a bag, logging a summary) still runs on a live context before rclpy
shuts down, and the node exits with status 0, without a traceback. A node started by a
tool (:class:`~arm_controller.engines.processes.ManagedProcess` sets ``ARM_CONTROLLER_PARENT_PID``)
also stops when that tool is gone, even if no signal came. Before ``close()`` the loop
sets ``node.interrupted`` so a node can keep its clean-up short.

A ``--params-file`` that is missing or malformed ends the node with one line naming the
file and exit status 2, like any bad parameter.
"""

from __future__ import annotations

import gc
import os
import re
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import get_default_context

from arm_controller.engines.processes import PARENT_PID_ENV
from arm_controller.limits import ensure_open_files
from arm_controller.nodes import ros_params
from arm_controller.signals import HANDLED_SIGNALS
from arm_controller.wire import EXIT_BAD_INPUT
from arm_sim.params import ConfigError

SPIN_SLICE = 0.1  # s: how often the loop looks at signals, the parent and the nodes' done flags
_PARAMS_FILE_ERROR = re.compile(r"Couldn't parse params file: '--params-file (?P<path>.*?)'\. Error: (?P<why>.*?)"
                                r"(?:, at /|$)")


def spin_while(executor: Executor, node: Node, keep_going: Callable[[], bool], period: float = SPIN_SLICE) -> None:
    """Spin inside the executor while ``keep_going()``, looked at every ``period`` s even under load.

    A steady-clock timer of ``node`` evaluates ``keep_going`` between callbacks and
    completes the future the executor spins on, which ends the spin at once (a signal
    handler cannot do that safely: the future's lock may be held when it runs). Spinning
    on a future keeps the dispatch inside the executor for the whole slice: one
    ``spin_once`` per message would return to Python, at 10 kHz more than a third of a step.
    """
    gc.freeze()  # what start-up built lives for the run: the collector need not scan it at every pass
    future: Future[None] = Future()

    def check() -> None:
        if not future.done() and not keep_going():
            future.set_result(None)

    timer = node.create_timer(period, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        while keep_going():
            executor.spin_until_future_complete(future, timeout_sec=period)
    finally:
        node.destroy_timer(timer)


class StopFlag:
    """Set by SIGINT, SIGTERM, SIGHUP, or by the death of the tool that started the node."""

    def __init__(self) -> None:
        self.signum = 0
        self.reason = ""
        self._start_ppid = os.getppid()
        text = os.environ.get(PARENT_PID_ENV, "")
        self._parent = int(text) if text.isdigit() else None

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if not self.signum:
            self.signum = signum
            self.reason = signal.Signals(signum).name

    def _parent_gone(self) -> bool:
        if self._parent is None:
            return False
        if os.getppid() != self._start_ppid:  # reparented: the direct parent has exited
            return True
        if self._parent == self._start_ppid:
            return False
        try:  # started through an intermediate (ip netns exec, a shell): watch the tool itself
            os.kill(self._parent, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False

    @property
    def requested(self) -> bool:
        """Whether the node should stop now (checked once per spin slice)."""
        if not self.signum and self._parent_gone():
            self.signum = int(signal.SIGTERM)
            self.reason = f"its parent (pid {self._parent}) is gone"
        return bool(self.signum)

    @contextmanager
    def installed(self) -> Iterator[StopFlag]:
        """Within the block the handled signals set this flag; the old handlers come back after."""
        previous = {sig: signal.signal(sig, self._on_signal) for sig in HANDLED_SIGNALS}
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def prog_name() -> str:
    """The executable's name, for one-line error messages."""
    return sys.argv[0].rsplit("/", 1)[-1]


def init_error(exc: RCLError) -> str:
    """One line for an rclpy.init failure, naming a bad --params-file."""
    text = str(exc)
    match = _PARAMS_FILE_ERROR.search(text)
    if match is None:
        return f"cannot initialise ROS: {text.split(', at /', 1)[0]}"
    path, why = match.group("path"), match.group("why")
    if not Path(path).exists():
        why = "no such file"
    elif Path(path).is_dir():
        why = "is a directory"
    elif not os.access(path, os.R_OK):
        why = "permission denied"
    else:
        why = f"not a valid ROS parameter file ({why})"
    return f"--params-file {path}: {why}"


def init_rclpy(args: Sequence[str] | None) -> bool:
    """rclpy.init without its signal handlers; False (one line printed) when it refuses the arguments.

    rcl logs its own ``Failed to parse global arguments`` on fd 2: what init writes there
    is held back and shown only when init succeeds, so a refusal stays one line; so is an
    open-file limit too low for ROS (:func:`arm_controller.limits.ensure_open_files`).
    """
    try:
        ensure_open_files()
    except OSError as exc:
        print(f"{prog_name()}: {exc.strerror}", file=sys.stderr)
        return False
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
        except RCLError as exc:
            failure: RCLError | None = exc
        else:
            failure = None
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if failure is not None:
            print(f"{prog_name()}: {init_error(failure)}", file=sys.stderr)
            return False
        ros_params.record_command_line(get_default_context(), sys.argv if args is None else args)
        held.seek(0)
        text = held.read()
        if text:
            sys.stderr.buffer.write(text)
            sys.stderr.flush()
    return True


def close_nodes(nodes: Sequence[Node], stop: StopFlag) -> None:
    """``close()`` then destroy each node (in the given order); ``interrupted`` tells close() to be quick."""
    for node in nodes:
        if stop.signum:
            node.interrupted = True  # type: ignore[attr-defined]
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()


def run_node(make: Callable[[], Node], args: Sequence[str] | None = None, period: float = SPIN_SLICE) -> int:
    """Init rclpy, build the node, spin until done, signalled or orphaned, clean up; return the exit code."""
    stop = StopFlag()
    with stop.installed():
        if not init_rclpy(args):
            return EXIT_BAD_INPUT
        node: Node | None = None
        code = 0
        try:
            node = make()
            ros_params.refuse_undeclared(node)  # a mistyped parameter must not run the default
            executor = EventsExecutor()
            executor.add_node(node)
            spin_while(executor, node, lambda: rclpy.ok() and not stop.requested and not getattr(node, "done", False),
                       period)
            code = int(getattr(node, "exit_code", 0))
        except (ConfigError, ParameterException, InvalidParameterTypeException) as exc:
            print(f"{prog_name()}: {exc}", file=sys.stderr)
            code = EXIT_BAD_INPUT
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if node is not None:
                if stop.signum and not getattr(node, "done", False):
                    node.get_logger().info(f"stopping: {stop.reason}")
                close_nodes([node], stop)
            if rclpy.ok():
                rclpy.shutdown()
    return code
