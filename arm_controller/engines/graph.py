"""The graph engine: plant, controller and recorder as separate ROS 2 processes.

One run = one private ROS domain (a :class:`DomainLease`, discovery limited to
localhost, never a domain where DDS ports are already bound), three processes started
with their effective parameter files, the plant driving the lockstep until
``duration``, the recorder closing the bag after the last step, the controller stopped
by PID. The bag is then scored like an in-process run.

Integrity (issue 9):

* every node inherits the lease's lock socket (so the domain stays leased while any node
  lives) and dies with this process (:class:`ManagedProcess`: parent-death signal);
* a signal (SIGINT, SIGTERM, SIGHUP, raised as :class:`~arm_controller.signals.Interrupted`)
  stops every node at once (SIGTERM to all groups, SIGKILL after 1.5 s): the recorder
  closes the bag marked *interrupted*, and :class:`RunInterrupted` says which run, how
  far it got and where the partial bag is;
* the plant aborts (exit 5) when a node that is not one of the graph's joins the domain,
  and a failed run names any foreign DDS participant found on the domain;
* a run never writes into another run's files: its parameter files and logs are created
  exclusively, and an existing one fails the run before anything is written or started;
* a run is good only when its bag's status (arm_controller.bags.runstatus) is ``complete``
  and holds every planned step.

Layout of an experiment directory (``runs/<date-time>/`` by default)::

    <controller>-<trajectory>/         the rosbag2 bag: metadata.yaml, *.mcap
    params/<controller>-<trajectory>-{plant,controller,recorder}.yaml   effective parameters
    logs/<controller>-<trajectory>-{plant,controller,recorder}.log (composed: -composed.log)
"""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import yaml

from arm_controller.bags.read import read_run
from arm_controller.bags.runstatus import read_status
from arm_controller.controllers import registry
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines.inprocess import RunFailed, run_label, start_on_reference
from arm_controller.engines.isolation import DomainLease, dds_sockets, describe_participants
from arm_controller.engines.live import LiveView, LiveViewError
from arm_controller.engines.processes import ManagedProcess, stop_all
from arm_controller.engines.switching import Switch, node_name
from arm_controller.result import RunResult
from arm_controller.signals import Interrupted
from arm_controller.wire import CLOCK, EXIT_LAW_FAILED, EXIT_MEANINGS, LAW_FAILED, TRACEBACK_HERE, check_namespace
from arm_sim.params import ConfigError, to_parameters
from arm_sim.plant import PlantConfig

NODE_MODULES = {
    "plant": "arm_controller.nodes.plant_node",
    "controller": "arm_controller.nodes.controller_node",
    "recorder": "arm_controller.nodes.recorder_node",
    "live": "arm_controller.nodes.live_node",  # only with run_graph(live=...): the Foxglove live view
    "switcher": "arm_controller.nodes.switcher_node",  # only in run_switching: the laws' lifecycle
}
# The names of the graph's nodes (the plant refuses others): the live view has two, `live`
# and `live_taps` (arm_controller.nodes.live_node.TAPS_NODE, the subscriptions it polls).
GRAPH_NODES = (*(n for n in NODE_MODULES if n != "switcher"), "live_taps")  # the switcher: run_switching only
LIVE_NODES = ("live", "live_taps")
_PROGRESS = re.compile(rb"step (\d+)/(\d+)")
# Flow control: the plant stays at most this many steps ahead of the recorder, well
# inside the publishers' history depth (1000), so a lagging recorder loses nothing.
MAX_LEAD_STEPS = 500
STOP_TIMEOUT = 1.5  # wall s: after a signal, how long the nodes get before SIGKILL (all at once)
RECORDER_CLOSE_WAIT = 2.0  # wall s: after a law failed, for the recorder to close its bag (failed) by itself


class RunInterrupted(Interrupted):
    """A signal stopped a graph run: which run, how far it got, where its partial bag is."""

    def __init__(self, signum: int, run: str, detail: str, bag: Path, stop_s: float) -> None:
        super().__init__(signum)
        self.run = run
        self.detail = detail
        self.bag = bag
        self.stop_s = stop_s

    def __str__(self) -> str:
        return (f"{self.run} interrupted by {self.name} {self.detail}; partial bag {self.bag} "
                f"(graph stopped {self.stop_s:.2f} s after the signal)")


def write_parameter_file(path: Path, node: str, values: Mapping[str, Any], exclusive: bool = False) -> Path:
    """Write ``values`` as ``node``'s ROS parameter file; ``exclusive`` refuses an existing file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
    with path.open("x" if exclusive else "w") as handle:
        handle.write(yaml.safe_dump({node: {"ros__parameters": plain}}, sort_keys=False))
    return path


def ros_arguments(namespace: str = "", remaps: Mapping[str, str] | None = None) -> list[str]:
    """rcl arguments (after ``--ros-args``) that put a node under ``namespace`` with ``remaps`` (from -> to)."""
    args = ["-r", f"__ns:={namespace}"] if namespace else []
    for source, target in (remaps or {}).items():
        args += ["-r", f"{source}:={target}"]
    return args


def _node_command(name: str, params_file: Path | None, overrides: Mapping[str, Any],
                  ros_args: Sequence[str] = ()) -> list[str]:
    cmd = [sys.executable, "-m", NODE_MODULES[name], "--ros-args", *ros_args]
    if params_file is not None:
        cmd += ["--params-file", str(params_file)]
    for key, value in overrides.items():
        cmd += ["-p", f"{key}:={yaml.safe_dump(value, default_flow_style=True).strip().removesuffix('...').strip()}"]
    return cmd


def _tail(path: Path, lines: int = 5) -> str:
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(text[-lines:])


def law_provenance(controller_type: str) -> dict[str, str]:
    """The recorder's parameters naming the law that runs (its run status records them)."""
    distribution, version = registry.provenance(controller_type)
    return {"law_distribution": distribution, "law_version": version, "law_label": registry.label(controller_type)}


def run_graph(
    plant: PlantConfig,
    controller: ControllerConfig,
    output_dir: Path,
    progress: Callable[[int, int], None] | None = None,
    clock_period_steps: int = 10,
    composed: bool = False,
    namespace: str = "",
    remaps: Mapping[str, str] | None = None,
    lease: DomainLease | None = None,
    peers: Sequence[str] = (),
    live: Mapping[str, Any] | LiveView | None = None,
    arm: str = "",
) -> tuple[RunResult, Path]:
    """Run one (controller, trajectory) through the graph; return the scored arrays and the bag.

    ``composed`` runs the same three nodes in one process on one executor
    (arm_controller.nodes.composed) instead of three processes. ``namespace`` (``/arm``)
    puts every node under it (``-r __ns:=``), ``remaps`` adds rcl remap rules to every node
    (e.g. ``{"/clock": "/arm/clock"}``); the bag records the names the recorder resolved.
    The run leases a ROS domain of its own, or runs on ``lease``, shared with the graphs
    under the namespaces ``peers``: the plant takes their nodes for its own, and each
    graph's ``/clock`` goes into its namespace (one domain holds one /clock).
    ``live`` (the live
    node's parameters, e.g. ``{"port": 8765, "rate": 100.0}``) starts the Foxglove live
    view (arm_controller.engines.live) for this run; a started :class:`LiveView` (one
    invocation's, serving every run) joins it instead. It dying early fails the run. ``arm``
    is the plant's ``urdf`` parameter (arm_controller.arms; "": its default, the paper's arm). Raises
    :class:`RunFailed` (the run is not good), :class:`RunInterrupted` (a signal) or
    :class:`~arm_controller.engines.isolation.NoFreeDomainError`.
    """
    name = f"{controller.controller_type}-{controller.trajectory}"
    bag = output_dir / name
    if bag.exists():
        raise RunFailed(f"{name}: {bag} exists already; choose another --output-dir")
    plant = start_on_reference(plant, controller.trajectory)
    steps = plant.steps
    namespaces = [check_namespace(ns, "namespace") for ns in (namespace, *peers)]
    members = [n for n in GRAPH_NODES if live is not None or n not in LIVE_NODES]  # the live view only when asked
    own = [f"{ns}/{n}" for ns in namespaces for n in members] if any(namespaces) else members
    if peers and namespaces[0]:
        # Two simulations cannot share one /clock: on a shared domain each graph's goes into its namespace.
        remaps = {CLOCK: f"{namespaces[0]}{CLOCK}", **(remaps or {})}
    node_params: dict[str, dict[str, Any]] = {
        "plant": {
            **to_parameters(plant), "expected_subscribers": 2, "clock_period_steps": clock_period_steps,
            "max_lead_steps": MAX_LEAD_STEPS, "graph_nodes": ",".join(own), **({"urdf": arm} if arm else {}),
        },
        "controller": to_parameters(controller),
        "recorder": {
            "output": str(bag), "expected_steps": steps,
            # What the run is, written into the bag's run status (arm_controller.bags.runstatus).
            "controller_type": controller.controller_type, "trajectory": controller.trajectory,
            "seed": plant.seed, "duration": plant.duration, **law_provenance(controller.controller_type),
            # /clock at steps 0, p, 2p, ... below `steps`; it may come after the lockstep.
            "expected_clock": -(-steps // clock_period_steps) if clock_period_steps > 0 else 0,
        },
    }
    live_params = live.params if isinstance(live, LiveView) else live
    if live_params is not None:
        node_params["live"] = dict(live_params)
        # The recorder, which receives every message anyway, republishes them decimated for it.
        node_params["recorder"]["live_rate"] = float(live_params.get("rate", 100.0))
    paths = {node: output_dir / "params" / f"{name}-{node}.yaml" for node in node_params}
    logs = output_dir / "logs"
    own_live = live is not None and not isinstance(live, LiveView)  # a live session of this run's own
    nodes = (("composed",) if composed else ("plant", "controller", "recorder")) + (("live",) if own_live else ())
    log = {n: logs / f"{name}-{n}.log" for n in nodes}
    for path in (*paths.values(), *log.values()):
        if path.exists():
            raise RunFailed(f"{name}: {path} exists already (another run's file); choose another --output-dir")
    # A stalled graph must not hang the experiment: bound the run from outside too.
    budget = 60.0 + steps / 200.0
    started = time.perf_counter()
    with nullcontext(lease) if lease is not None else DomainLease() as leased:
        try:
            # rcl gives a section to the node of that fully qualified name: /ns/<node> under a namespace.
            files = {node: write_parameter_file(paths[node], f"{namespaces[0]}/{node}" if namespaces[0] else node,
                                                values, exclusive=True)
                     for node, values in node_params.items()}
        except FileExistsError as exc:
            raise RunFailed(f"{name}: {exc.filename} exists already (another run's file); "
                            "choose another --output-dir") from None
        logs.mkdir(parents=True, exist_ok=True)
        run = _GraphRun(name, bag, leased, log, budget, progress, steps, plant.dt,
                        ros_arguments(namespaces[0], remaps),
                        run_label(controller.controller_type, controller.trajectory, plant.seed), live)
        if composed:
            run.composed(files)
        else:
            run.processes(files)
    wall = time.perf_counter() - started
    if progress is not None:
        progress(steps, steps)
    status = read_status(bag)
    if status is not None and not status.complete:
        raise RunFailed(f"{name}: the bag's run status is {status.summary()}{run.foreign_note()}")
    result = read_run(bag)
    result.trajectory = controller.trajectory
    result.seed = plant.seed
    result.wall_s = wall
    result.engine = "composed" if composed else "graph"
    if result.steps != steps:
        raise RunFailed(f"{name}: the bag holds {result.steps} controller states, expected {steps}"
                        f"{run.foreign_note()}")
    return result, bag


def run_switching(
    plant: PlantConfig,
    controllers: Sequence[ControllerConfig],
    switches: Sequence[Switch],
    output_dir: Path,
    progress: Callable[[int, int], None] | None = None,
    clock_period_steps: int = 10,
    arm: str = "",
) -> Path:
    """One run through the graph whose law in command switches as ``switches`` say; the bag.

    Every law of ``controllers`` (one config per law of the schedule, all on one
    trajectory) runs as a controller node of its own (``controller_<law>``,
    ``autostart: false``, ``standby: hot``) beside the plant, the recorder and the
    switcher (arm_controller.nodes.switcher_node). The bag's ``/controller_state`` says
    which law commanded each step (``controller_type``). Raises :class:`RunFailed`
    (not good), :class:`RunInterrupted` (a signal).
    """
    trajectory = controllers[0].trajectory
    by_law = {c.controller_type: c for c in controllers}
    laws = list(dict.fromkeys(s.law for s in switches))
    label = "switch-" + "-".join(s.law for s in switches)
    name = f"{label}-{trajectory}"
    bag = output_dir / name
    if bag.exists():
        raise RunFailed(f"{name}: {bag} exists already; choose another --output-dir")
    plant = start_on_reference(plant, trajectory)
    steps = plant.steps
    controller_nodes = [node_name(law) for law in laws]
    schedule = ",".join(f"{s.law}:{s.time_s!r}" for s in switches)
    node_params: dict[str, dict[str, Any]] = {
        "plant": {
            **to_parameters(plant), "expected_subscribers": 2 + len(laws), "clock_period_steps": clock_period_steps,
            # No graph_nodes: the lockstep plant's exclusivity check takes a second publisher of
            # commands for a foreign graph, and here one controller per law has one. The leased
            # domain keeps other graphs out; the recorder still marks cross-talk (stamps).
            "max_lead_steps": MAX_LEAD_STEPS, **({"urdf": arm} if arm else {}),
        },
        **{node_name(law): {**to_parameters(by_law[law]), "autostart": False, "standby": "hot"} for law in laws},
        "recorder": {
            "output": str(bag), "expected_steps": steps, "controller_type": label, "trajectory": trajectory,
            "seed": plant.seed, "duration": plant.duration,
            "expected_clock": -(-steps // clock_period_steps) if clock_period_steps > 0 else 0,
        },
        "switcher": {"schedule": schedule},
    }
    paths = {node: output_dir / "params" / f"{name}-{node}.yaml" for node in node_params}
    logs = output_dir / "logs"
    log = {n: logs / f"{name}-{n}.log" for n in node_params}
    for path in (*paths.values(), *log.values()):
        if path.exists():
            raise RunFailed(f"{name}: {path} exists already (another run's file); choose another --output-dir")
    budget = 60.0 + steps / 200.0
    with DomainLease() as leased:
        files = {node: write_parameter_file(paths[node], node, values, exclusive=True)
                 for node, values in node_params.items()}
        logs.mkdir(parents=True, exist_ok=True)
        run = _GraphRun(name, bag, leased, log, budget, progress, steps, plant.dt)
        run.switching(files, controller_nodes)
    if progress is not None:
        progress(steps, steps)
    status = read_status(bag)
    if status is not None and not status.complete:
        raise RunFailed(f"{name}: the bag's run status is {status.summary()}{run.foreign_note()}")
    return bag


class _GraphRun:
    """The processes of one run on one leased domain; all of them ended however the run ends."""

    def __init__(self, name: str, bag: Path, lease: DomainLease, log: Mapping[str, Path], budget: float,
                 progress: Callable[[int, int], None] | None, steps: int, dt: float,
                 ros_args: Sequence[str] = (), label: str = "",
                 live: Mapping[str, Any] | LiveView | None = None) -> None:
        self.name = name
        self.label = label or name  # how a failed law's run is named (as in process)
        self.bag = bag
        self.domain_id = lease.domain_id
        self.env = lease.env()
        self.lock_fd = lease.lock_fd
        self.log = log
        self.budget = budget
        self.progress = progress
        self.steps = steps
        self.dt = dt
        self.ros_args = list(ros_args)  # namespace and remaps, for every node
        self.step = 0  # the last step the plant reported (progress lines, "stopped at step k/N")
        self.procs: dict[str, ManagedProcess] = {}
        self.reader: threading.Thread | None = None
        self._own_pids: set[int] = set()
        self.live = live  # the invocation's live view, or the parameters of one for this run alone
        self.joined: LiveView | None = None
        self.own_live: LiveView | None = None

    # -- starting and ending ------------------------------------------------------------

    def start(self, node: str, cmd: list[str], stderr: int | None = None) -> ManagedProcess:
        """Start ``cmd`` with the lease inherited, its output in its own (new) log."""
        proc = ManagedProcess(cmd, env=self.env, stdout=self.log[node],
                              stderr=self.log[node] if stderr is None else stderr,
                              pass_fds=(self.lock_fd,), exclusive=True, name=node)
        self.procs[node] = proc
        self._own_pids.add(proc.pid)
        return proc

    def start_live(self, files: Mapping[str, Path]) -> dict[str, ManagedProcess]:
        """Join the live view to this run (``{"live": its process}``, watched), else nothing."""
        if "live" not in files:
            return {}
        view = self.live
        try:
            if not isinstance(view, LiveView):
                view = self.own_live = LiveView(view or {}, self.log["live"])
                view.start()
            self._own_pids.add(view.pid)
            view.join(self.name, self.domain_id, self.lock_fd, files["live"], self.ros_args)
        except (LiveViewError, ConfigError) as exc:
            raise self.failed(str(exc)) from None
        self.joined = view
        assert view.process is not None
        return {"live": view.process}

    def processes(self, files: Mapping[str, Path]) -> None:
        """Recorder, controller and plant as three processes (and the live view when asked)."""
        try:
            live = self.start_live(files)
            recorder = self.start("recorder", _node_command("recorder", files["recorder"], {}, self.ros_args))
            ctrl = self.start("controller", _node_command("controller", files["controller"], {}, self.ros_args))
            self.run_plant(files, recorder, {"controller": ctrl, "recorder": recorder, **live})
        except Interrupted as exc:
            raise self.interrupted(exc) from None
        finally:
            self.stop_rest()

    def run_plant(self, files: Mapping[str, Path], recorder: ManagedProcess,
                  others: Mapping[str, ManagedProcess]) -> None:
        """Start the plant last, follow it to its end, then wait for the recorder to hold every step."""
        plant = self.start("plant", _node_command("plant", files["plant"], {}, self.ros_args), stderr=subprocess.PIPE)
        code = self.follow_plant(plant, others)
        if code != 0:
            meaning = EXIT_MEANINGS.get(code, "see log")
            raise self.failed(f"plant exited with status {code} ({meaning}): {_tail(self.log['plant'], 2)}")
        try:
            recorder_code = recorder.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            raise self.failed(
                f"the recorder did not receive all {self.steps} steps: {_tail(self.log['recorder'], 2)}"
            ) from None
        if recorder_code != 0:
            raise self.failed(f"recorder exited with status {recorder_code}: {_tail(self.log['recorder'], 2)}")

    def switching(self, files: Mapping[str, Path], controllers: Sequence[str]) -> None:
        """Recorder, one controller per law, the switcher and the plant (run_switching)."""
        try:
            recorder = self.start("recorder", _node_command("recorder", files["recorder"], {}, self.ros_args))
            others = {"recorder": recorder}
            for node in controllers:
                others[node] = self.start(node, _node_command("controller", files[node], {},
                                                              [*self.ros_args, "-r", f"__node:={node}"]))
            others["switcher"] = self.start("switcher", _node_command("switcher", files["switcher"], {},
                                                                      self.ros_args))
            self.run_plant(files, recorder, others)
        except Interrupted as exc:
            raise self.interrupted(exc) from None
        finally:
            self.stop_rest()

    def composed(self, files: Mapping[str, Path]) -> None:
        """The three nodes in one process (arm_controller.nodes.composed)."""
        cmd = [sys.executable, "-m", "arm_controller.nodes.composed", "--plant-params", str(files["plant"]),
               "--controller-params", str(files["controller"]), "--recorder-params", str(files["recorder"])]
        if self.ros_args:
            cmd += ["--ros-args", *self.ros_args]
        try:
            live = self.start_live(files)
            proc = self.start("composed", cmd, stderr=subprocess.PIPE)
            code = self.follow_plant(proc, live)
            if code == EXIT_LAW_FAILED:
                raise self.law_failed("composed") or self.failed(f"the law failed: {_tail(self.log['composed'], 2)}")
            if code != 0:
                raise self.failed(f"composed graph exited with status {code} "
                                  f"({EXIT_MEANINGS.get(code, 'see log')}): {_tail(self.log['composed'], 2)}")
        except Interrupted as exc:
            raise self.interrupted(exc) from None
        finally:
            self.stop_rest()

    def stop_rest(self) -> None:
        """End what still runs (the controller after a good run; everything after a failure), at once."""
        joined, self.joined = self.joined, None
        if joined is not None:
            with contextlib.suppress(LiveViewError):  # one that cannot leave is ended below or by the invocation
                joined.leave()
        if self.own_live is not None:
            self.own_live.close()
        running = [p for p in self.procs.values() if p.running()]
        if running:
            stop_all(running, signal.SIGINT, timeout=5.0, kill_timeout=1.0)
        self.join_reader(1.0)  # before the pipes close: the plant is gone, its stderr at EOF
        for proc in self.procs.values():
            proc.stop()  # reaps and closes files; a no-op for an ended process

    def interrupted(self, exc: Interrupted) -> RunInterrupted:
        """Stop every node at once after ``exc``'s signal and say how far the run got."""
        times = stop_all(self.procs.values(), signal.SIGTERM, timeout=STOP_TIMEOUT, kill_timeout=0.5)
        stop_s = max(times.values(), default=0.0)
        self.join_reader(0.5)
        killed = [n for n, p in self.procs.items() if p.returncode == -signal.SIGKILL]
        status = read_status(self.bag)
        if not self.procs:
            detail = "before its nodes started"
        elif status is not None:
            detail = (f"at sim t = {status.time_s:.4f} s ({status.recorded_steps}/{status.planned_steps or self.steps}"
                      f" steps recorded, bag marked {status.status})")
        else:
            detail = f"at sim t = {self.step * self.dt:.4f} s (step {self.step}/{self.steps})"
            if not (self.bag / "metadata.yaml").exists():
                detail += ", bag not closed (arm-bag-recover can rebuild it)"
        if killed:
            detail += f"; {', '.join(killed)} killed after {STOP_TIMEOUT:g} s"
        return RunInterrupted(exc.signum, self.name, detail, self.bag, stop_s)

    def failed(self, message: str) -> RunFailed:
        return RunFailed(f"{self.name}: {message}{self.foreign_note()}")

    def law_failed(self, node: str) -> RunFailed | None:
        """The controller's own line (:data:`~arm_controller.wire.LAW_FAILED`) in ``node``'s log, as
        the in-process engine words it: the traceback is in that log (None: no such line)."""
        try:
            lines = self.log[node].read_text(errors="replace").splitlines()
        except OSError:
            return None
        found = [line[len(LAW_FAILED):] for line in lines if line.startswith(LAW_FAILED)]
        if not found:
            return None
        return RunFailed(f"{self.label}: {found[-1].replace(TRACEBACK_HERE, f'(traceback in {self.log[node]})')}")

    def foreign_note(self) -> str:
        """``; foreign DDS participant(s) on ROS_DOMAIN_ID d: ...`` when the domain holds others."""
        sockets = dds_sockets(self.domain_id, exclude_pids=self._own_pids)
        return f"; {describe_participants(self.domain_id, sockets)}" if sockets else ""

    # -- following the plant --------------------------------------------------------------

    def follow_plant(self, plant: ManagedProcess, others: Mapping[str, ManagedProcess]) -> int:
        """Follow the plant's stderr (log, progress) and wait for it to end the run; fail fast
        when another node dies first or the run overruns its budget."""
        self.reader = threading.Thread(target=self._follow, args=(plant,), daemon=True)
        self.reader.start()
        deadline = time.monotonic() + self.budget
        while True:
            try:
                code = plant.wait(timeout=0.2)
                break
            except subprocess.TimeoutExpired:
                pass
            for node, proc in others.items():
                other = proc.returncode
                # The recorder ends by itself (status 0) once it has every step, possibly
                # while the plant is still waiting for its last samples to be acknowledged.
                if other is not None and not (node == "recorder" and other == 0):
                    if other == EXIT_LAW_FAILED:
                        self._let_recorder_close(others.get("recorder"))
                        failure = self.law_failed(node)
                        if failure is not None:
                            raise failure
                    raise self.failed(f"the {node} exited early with status {other}: {_tail(self.log[node], 2)}")
            if time.monotonic() > deadline:
                raise self.failed(f"the plant did not finish within {self.budget:.0f} s")
        self.join_reader(5.0)
        return code

    @staticmethod
    def _let_recorder_close(recorder: ManagedProcess | None) -> None:
        """A failed law's controller said so on /diagnostics: the recorder closes its bag
        (status failed) by itself; give it a moment before it is stopped."""
        if recorder is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                recorder.wait(timeout=RECORDER_CLOSE_WAIT)

    def join_reader(self, timeout: float) -> None:
        if self.reader is not None:
            self.reader.join(timeout=timeout)

    def _follow(self, proc: ManagedProcess) -> None:
        """Copy the plant's stderr to its log and turn its progress lines into callbacks."""
        stream = proc.popen.stderr
        assert stream is not None
        with self.log[proc.name].open("ab") as out:
            for line in stream:
                out.write(line)
                out.flush()  # a live log: a few lines per simulated second
                match = _PROGRESS.search(line)
                if match:
                    self.step = int(match.group(1))
                    if self.progress is not None:
                        self.progress(self.step, int(match.group(2)))
