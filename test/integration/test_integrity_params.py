"""Issue 9, parameters, bounds, output directories and environment faults of the tools.

- nodes refuse parameters they do not declare (``-p``, ``--params-file``, ``/**``), with the
  closest valid name, and take every float spelling (ints and float text too);
- ``arm-experiment --set`` refuses keys the command line owns and keys no planned run uses;
  a ``--config-dir`` file is honoured completely (seed, duration) or refused;
- runs too short to score or too long for the memory or disk at hand are refused up front;
- one invocation's output directory is its own; a bad output path, a read-only place and a
  closed stdout give one line and exit 2, never a traceback.

Node cases start one process per case (concurrently, on one leased domain) and end each by
its PID; the rest runs ``plan()`` in this process or the tools as subprocesses.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

import pytest
from graph_helpers import output_lines

from arm_controller import paths
from arm_controller.cli import experiment
from arm_controller.cli import study as study_cli
from arm_controller.engines import budget
from arm_controller.engines.isolation import DomainLease
from arm_controller.paths import config_dir
from arm_controller.study import plan as study_plan
from arm_sim.params import ConfigError, as_float, load_yaml, parse
from arm_sim.plant import PlantConfig

WAIT = 40.0  # wall s: the longest any node or tool may take here
PY = sys.executable


def tool(module: str, *args: str, cwd: Path | None = None, shell_suffix: str = "") -> subprocess.CompletedProcess[str]:
    """Run ``python -m module args``; ``shell_suffix`` (e.g. ``>&-``) goes through bash."""
    cmd = [PY, "-m", module, *args]
    if shell_suffix:
        line = " ".join(f"'{c}'" for c in cmd) + " " + shell_suffix
        return subprocess.run(["bash", "-c", line], capture_output=True, text=True, timeout=WAIT * 3,
                              cwd=cwd, check=False)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=WAIT * 3, cwd=cwd, check=False)


def one_line(proc: subprocess.CompletedProcess[str], prog: str, code: int = 2) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = output_lines(proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{prog}: "), lines[0]
    return lines[0]


# --- nodes: unknown parameters and float spellings ---------------------------------------

PLANT = "arm_controller.nodes.plant_node"
CONTROLLER = "arm_controller.nodes.controller_node"
RECORDER = "arm_controller.nodes.recorder_node"
COMPOSED = "arm_controller.nodes.composed"

# (case id, module, args; "{dir}" is the case's directory, files are written there first)
# -> (the parameter named, the closest valid name or None)
REFUSED_NODE_CASES = {
    "plant -p bogus": (PLANT, ["--ros-args", "-p", "bogus:=1"], {}, "bogus", None),
    "plant -p m11": (PLANT, ["--ros-args", "-p", "m11:=2.0"], {}, "m11", "m1"),
    "plant file mass3": (PLANT, ["--ros-args", "--params-file", "{dir}/p.yaml"],
                         {"p.yaml": "plant:\n  ros__parameters:\n    mass3: 1.0\n"}, "mass3", None),
    "plant file /** dtt": (PLANT, ["--ros-args", "--params-file", "{dir}/p.yaml"],
                           {"p.yaml": "/**:\n  ros__parameters:\n    dtt: 0.0001\n"}, "dtt", "dt"),
    "pid -p kpp": (CONTROLLER, ["--ros-args", "-p", "controller_type:=pid", "-p", "kpp:=[1.0,2.0]"], {},
                   "kpp", "kp"),
    "pid -p lumped_bound (an nftsmc key)": (
        CONTROLLER, ["--ros-args", "-p", "controller_type:=pid", "-p", "lumped_bound:=[1.0,1.0]"], {},
        "lumped_bound", None),
    "nftsmc file lumped_bund": (
        CONTROLLER, ["--ros-args", "--params-file", "{dir}/c.yaml"],
        {"c.yaml": "controller:\n  ros__parameters:\n    controller_type: nftsmc\n    lumped_bund: [1.0, 1.0]\n"},
        "lumped_bund", "lumped_bound"),
    "recorder -p outptu": (RECORDER, ["--ros-args", "-p", "outptu:={dir}/bag"], {}, "outptu", "output"),
    "composed recorder file outptu": (
        COMPOSED, ["--plant-params", "{dir}/p.yaml", "--controller-params", "{dir}/c.yaml",
                   "--recorder-params", "{dir}/r.yaml"],
        {"p.yaml": "plant:\n  ros__parameters:\n    duration: 0.01\n",
         "c.yaml": "controller:\n  ros__parameters:\n    controller_type: pid\n",
         "r.yaml": "recorder:\n  ros__parameters:\n    outptu: x\n"},
        "outptu", "output"),
}

# Accepted overrides: rclpy's own parameters, ints and float text for float parameters.
# (args, files, the plant's "ready" line must show this)
ACCEPTED_NODE_CASES = {
    "builtin use_sim_time, qos_overrides": (
        ["-p", "use_sim_time:=false", "-p", "qos_overrides./joint_states.publisher.depth:=10"], {},
        "dt = 0.0001 s, 100000 steps (10 s)"),
    "-p duration:=2 (int), dt:=\"2e-4\" (string)": (["-p", "duration:=2", "-p", 'dt:="2e-4"'], {},
                                                   "dt = 0.0002 s, 10000 steps (2 s)"),
    "-p dt:=1_000e-7 (string), duration:=1.5e0": (["-p", "dt:=1_000e-7", "-p", "duration:=1.5e0"], {},
                                                  "dt = 0.0001 s, 15000 steps (1.5 s)"),
    "file dt: 2e-4, duration: 3 (int), disturbance_bound: [0, 0] (ints)": (
        ["--params-file", "{dir}/p.yaml"],
        {"p.yaml": "plant:\n  ros__parameters:\n    dt: 2e-4\n    duration: 3\n    disturbance_bound: [0, 0]\n"},
        "dt = 0.0002 s, 15000 steps (3 s)"),
    # A rule for the plant alone wins over its file's section (issue 16 item 15: -p duration:=2.0 would not).
    "-p plant:duration:=2.0 after model.yaml, plant.yaml": (
        ["--params-file", str(config_dir() / "model.yaml"), "--params-file", str(config_dir() / "plant.yaml"),
         "-p", "plant:duration:=2.0"], {}, "dt = 0.0001 s, 20000 steps (2 s)"),
}


def _prepare(directory: Path, args: Sequence[str], files: dict[str, str]) -> list[str]:
    directory.mkdir(parents=True)
    for name, text in files.items():
        (directory / name).write_text(text)
    return [a.replace("{dir}", str(directory)) for a in args]


def _stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@pytest.fixture(scope="module")
def node_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[int | None, str, Path]]:
    """Every node case at once on one leased domain: id -> (exit status or None, output, dir).

    Refused cases must exit by themselves; accepted ones are stopped (by PID) once the
    plant's ready line is out."""
    root = tmp_path_factory.mktemp("nodes")
    cases = [(k, m, a, f) for k, (m, a, f, _, _) in REFUSED_NODE_CASES.items()]
    cases += [(k, PLANT, ["--ros-args", *a], f) for k, (a, f, _) in ACCEPTED_NODE_CASES.items()]
    out: dict[str, tuple[int | None, str, Path]] = {}
    with DomainLease() as lease:
        hung = _run_node_cases(cases, root / "all", lease.env(), out)
        # Fast DDS's shared-memory transport can, rarely, stall a participant that is created
        # while a dozen others start at once (seen once in CI: no output for 40 s), or end its
        # process before it wrote a line (seen once in CI: exit, empty output); such a case
        # gets one more try on its own, so what is tested is the node, not that race.
        hung += [key for key, (_, text, _) in out.items() if not text.strip()]
        if hung:
            _run_node_cases([c for c in cases if c[0] in hung], root / "retry", lease.env(), out)
    return out


def _run_node_cases(cases: Sequence[tuple[str, str, list[str], dict[str, str]]], root: Path,
                    env: dict[str, str], out: dict[str, tuple[int | None, str, Path]]) -> list[str]:
    """Start ``cases`` at once, fill ``out`` as they end (or are ready); return the keys that did neither."""
    procs: dict[str, tuple[subprocess.Popen[str], Path]] = {}
    try:
        for n, (key, module, args, files) in enumerate(cases):
            directory = root / f"case{n}"
            argv = _prepare(directory, args, files)
            log = (directory / "out.log").open("w")
            procs[key] = (subprocess.Popen([PY, "-m", module, *argv], env=env, cwd=directory,
                                           stdout=log, stderr=subprocess.STDOUT, text=True), directory)
            log.close()
        deadline = time.monotonic() + WAIT
        pending = dict(procs)
        while pending and time.monotonic() < deadline:
            for key, (proc, directory) in list(pending.items()):
                text = (directory / "out.log").read_text()
                if proc.poll() is not None or (key in ACCEPTED_NODE_CASES and "plant ready" in text):
                    _stop(proc)
                    out[key] = (proc.returncode if key in REFUSED_NODE_CASES else None,
                                (directory / "out.log").read_text(), directory)
                    del pending[key]
            time.sleep(0.05)
    finally:
        for proc, _ in procs.values():
            _stop(proc)
    return list(pending)


@pytest.mark.parametrize("case", list(REFUSED_NODE_CASES))
def test_node_refuses_an_undeclared_parameter_naming_the_closest(node_runs, case):
    _, _, _, name, closest = REFUSED_NODE_CASES[case]
    assert case in node_runs, f"{case}: did not exit within {WAIT:g} s"
    code, text, directory = node_runs[case]
    assert code == 2, (code, text)
    assert "Traceback" not in text, text
    lines = output_lines(text)
    assert len(lines) == 1, text  # refused before the node logged or made anything
    assert f"parameter '{name}'" in lines[0] and "not a parameter of node" in lines[0], lines[0]
    if closest is None:
        assert "closest valid" not in lines[0], lines[0]
    else:
        assert f"closest valid: '{closest}'" in lines[0], lines[0]
    assert not list(directory.glob("**/*.mcap")), "a refused recorder must not create a bag"


@pytest.mark.parametrize("case", list(ACCEPTED_NODE_CASES))
def test_node_takes_builtin_parameters_and_every_float_spelling(node_runs, case):
    assert case in node_runs, f"{case}: no ready line within {WAIT:g} s"
    _, text, _ = node_runs[case]
    expected = ACCEPTED_NODE_CASES[case][2]
    assert "plant ready" in text and expected in text, text
    assert "Traceback" not in text and "expecting type" not in text, text


def test_a_p_rule_that_a_params_file_section_beats_is_one_line_naming_the_fix(tmp_path: Path) -> None:
    """The README's hand-start line plus -p duration:=2.0: rcl gives the plant its file's 10.0."""
    args = ["--ros-args", "--params-file", str(config_dir() / "model.yaml"), "--params-file",
            str(config_dir() / "plant.yaml"), "-p", "duration:=2.0"]
    with DomainLease() as lease:
        proc = subprocess.run([PY, "-m", PLANT, *args], env=lease.env(), cwd=tmp_path, capture_output=True,
                              text=True, timeout=WAIT, check=False)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = output_lines(proc.stdout + proc.stderr)
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    assert lines[0].startswith("plant_node.py: node 'plant': parameter 'duration': -p duration:=2.0 did not take: "
                               "the node has 10.0"), lines[0]
    assert "give -p plant:duration:=2.0 instead" in lines[0], lines[0]


# --- number spellings --------------------------------------------------------------------

# spelling -> the float it stands for (YAML 1.2 core schema, and Python's float())
SPELLINGS = {
    "1e6": 1e6, "1.0e6": 1e6, "1E6": 1e6, "1.0e+6": 1e6, "1e-3": 1e-3, "-2.5e-1": -0.25, "1.e3": 1000.0,
    ".5": 0.5, "-.5": -0.5, "+.5": 0.5, "1_000.0": 1000.0, "2": 2.0, ".inf": math.inf, "-.inf": -math.inf,
}


@pytest.mark.parametrize(("text", "value"), list(SPELLINGS.items()))
def test_every_float_spelling_is_a_number_in_files_set_and_text(text, value):
    loaded = load_yaml(f"v: {text}\n")["v"]
    assert isinstance(loaded, int | float) and not isinstance(loaded, bool), (text, loaded)
    assert float(loaded) == value
    assert as_float(text) == value  # the same spelling arriving as text (a quoted value, a node string)
    if math.isfinite(value) and value > 0:
        for given in (loaded, text):  # a positive float parameter takes it, as a float
            m1 = parse(PlantConfig, {"m1": given}).m1
            assert isinstance(m1, float) and m1 == value
    else:  # inf, and negatives, are numbers refused by the range, not strings refused by type
        with pytest.raises(ConfigError, match=r"expected a float in \(0, inf\)"):
            parse(PlantConfig, {"m1": loaded})


def test_nan_and_words_are_not_silently_taken():
    assert math.isnan(load_yaml("v: .nan\n")["v"])
    with pytest.raises(ConfigError, match="got nan"):
        parse(PlantConfig, {"m1": ".nan"})
    for text in ("heavy", "1e", "e5", "1.0.0", ""):
        assert as_float(text) is None
        with pytest.raises(ConfigError, match="expected a float"):
            parse(PlantConfig, {"m1": text})
    assert load_yaml("v: 08\n")["v"] == "08"  # not a float spelling (nor a YAML 1.1 int)
    assert load_yaml("v: 12\n")["v"] == 12 and isinstance(load_yaml("v: 12\n")["v"], int)


def _args(*argv: str) -> argparse.Namespace:
    return experiment.build_parser().parse_args(["--engine", "inprocess", "--no-progress", *argv])


def test_set_takes_yaml_12_numbers():
    (spec,) = experiment.plan(_args("--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01",
                                    "--set", "plant.m1=1e6", "--set", "pid.kp=[1.0e6, 2E3]"))
    assert spec.plant.m1 == 1e6
    assert spec.controller.kp == (1e6, 2e3)  # type: ignore[attr-defined]


# --- --set and --config-dir ----------------------------------------------------------------

# (--set item, controllers) -> fragments of the one-line error
SET_REFUSALS = [
    ("plant.seed=5", "pid", ["'seed'", "use --seed"]),
    ("plant.duration=3", "pid", ["'duration'", "use --duration"]),
    ("controller.trajectory=aperiodic", "pid", ["'trajectory'", "use --trajectories"]),
    ("nftsmc.trajectory=aperiodic", "pid,nftsmc", ["'trajectory'", "use --trajectories"]),
    ("pid.controller_type=nftsmc", "pid", ["'controller_type'", "use --controllers"]),
    ("plant.initial_position=[0.1, 0.2]", "pid", ["'initial_position'", "on the reference"]),
    ("nftsmc.kp=[1.0, 1.0]", "pid", ["'kp'", "nftsmc is not among the planned controllers (pid)"]),
    ("nftsmc.lumped_bound=[1.0, 1.0]", "pid,nftsmc_tde", ["nftsmc is not among the planned"]),
    ("pid.kpp=[1.0, 1.0]", "pid", ["'kpp'", "not a parameter of pid", "closest valid: 'kp'"]),
    ("controller.kp=[1.0, 1.0]", "nftsmc,nftsmc_tde", ["'kp'", "not a parameter of nftsmc or nftsmc_tde"]),
    ("plant.mass3=1.0", "pid", ["'mass3'", "unknown parameter"]),
    ("plant.m11=1.0", "pid", ["'m11'", "closest valid: 'm1'"]),
    ("plant.m1=-1", "pid", ["'m1'", "(0, inf)"]),
]


@pytest.mark.parametrize(("item", "controllers", "fragments"), SET_REFUSALS, ids=[s[0] for s in SET_REFUSALS])
def test_set_refuses_cli_owned_and_unused_keys(item, controllers, fragments):
    with pytest.raises(ConfigError) as info:
        experiment.plan(_args("--controllers", controllers, "--duration", "0.01", "--set", item))
    text = str(info.value)
    assert text.startswith(f"--set {item}: "), text
    assert "\n" not in text
    for fragment in fragments:
        assert fragment in text, (fragment, text)


@pytest.mark.parametrize(("argv", "fragments"), [
    (["--controllers", "pid,pid"], ["--controllers", "'pid' twice"]),
    (["--trajectories", "periodic,periodic"], ["--trajectories", "'periodic' twice"]),
    (["--seed", str(2**63)], ["--seed", "int64"]),
    (["--set", f"plant.seed={2**63}"], ["'seed'", "use --seed"]),
    (["--set", f"nftsmc.p={2**64 + 1}"], ["'p'", "64-bit"]),
])
def test_other_inputs_no_run_could_honour_are_refused(argv, fragments):
    with pytest.raises(ConfigError) as info:
        experiment.plan(_args("--duration", "0.01", *argv))
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_set_controller_applies_to_the_planned_controllers_that_have_the_key():
    specs = experiment.plan(_args("--controllers", "pid,nftsmc", "--trajectories", "periodic", "--duration", "0.01",
                                  "--set", "controller.kp=[7.0, 8.0]", "--set", "controller.m1=2.5"))
    pid, nftsmc = (s.controller for s in specs)
    assert pid.kp == (7.0, 8.0) and not hasattr(pid, "m1")  # type: ignore[attr-defined]  # PID has no model
    assert nftsmc.m1 == 2.5 and not hasattr(nftsmc, "kp")  # type: ignore[attr-defined]


def _config_copy(tmp_path: Path) -> Path:
    directory = tmp_path / "config"
    shutil.copytree(config_dir(), directory)
    return directory


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (path, old)
    path.write_text(text.replace(old, new))


def test_config_dir_seed_and_duration_are_honoured_unless_the_option_is_given(tmp_path):
    directory = _config_copy(tmp_path)
    _edit(directory / "plant.yaml", "    seed: 0 ", "    seed: 5 ")
    _edit(directory / "plant.yaml", "    duration: 10.0 ", "    duration: 0.02 ")
    base = ("--controllers", "pid", "--trajectories", "periodic", "--config-dir", str(directory))
    (spec,) = experiment.plan(_args(*base))
    assert (spec.plant.seed, spec.plant.duration, spec.plant.steps) == (5, 0.02, 200)
    (spec,) = experiment.plan(_args(*base, "--seed", "3", "--duration", "0.01"))
    assert (spec.plant.seed, spec.plant.duration) == (3, 0.01)  # the options win
    # ...and what runs is what the file says.
    proc = tool("arm_controller.cli.experiment", "--engine", "inprocess", "--no-progress", "--format", "json", *base)
    assert proc.returncode == 0, proc.stderr
    (run,) = json.loads(proc.stdout)["runs"]
    assert (run["seed"], run["duration_s"], run["steps"]) == (5, 0.02, 200)
    assert "--duration" in experiment.build_parser().format_help()
    assert "wins over the file" in experiment.build_parser().format_help()


@pytest.mark.parametrize(("name", "line", "key", "fragment"), [
    ("pid.yaml", "    controller_type: pid  # Control law\n", "trajectory", "use --trajectories"),
    ("plant.yaml", "    seed: 0  # Seed of the disturbance generator", "initial_position", "on the reference"),
])
def test_config_dir_file_that_would_be_overridden_is_refused(tmp_path, name, line, key, fragment):
    directory = _config_copy(tmp_path)
    extra = "    trajectory: aperiodic\n" if key == "trajectory" else "\n    initial_position: [0.1, 0.2]"
    _edit(directory / name, line, line + extra)
    with pytest.raises(ConfigError) as info:
        experiment.plan(_args("--controllers", "pid", "--duration", "0.01", "--config-dir", str(directory)))
    text = str(info.value)
    assert text.startswith(str(directory / name)) and f"'{key}'" in text and fragment in text, text
    assert "remove it from the file" in text


# --- bounds --------------------------------------------------------------------------------


@pytest.mark.parametrize(("duration", "steps"), [("1e-9", 0), ("0.0001", 1), ("0.00014", 1)])
def test_a_run_too_short_to_score_is_refused_up_front(duration, steps):
    with pytest.raises(ConfigError) as info:
        experiment.plan(_args("--controllers", "pid", "--duration", duration))
    text = str(info.value)
    assert f"= {steps} step(s)" in text and "at least 2 samples" in text and "duration >= 0.0002 s" in text
    (spec,) = experiment.plan(_args("--controllers", "pid", "--trajectories", "periodic", "--duration", "0.0002"))
    assert spec.plant.steps == 2  # the shortest run that scores


def test_too_short_through_the_cli_is_one_line_not_a_traceback():
    proc = tool("arm_controller.cli.experiment", "--engine", "inprocess", "--no-progress", "--duration", "1e-9")
    assert "at least 2 samples" in one_line(proc, "arm-experiment")
    proc = tool("arm_controller.cli.study", "--duration", "1e-9", "--graph-cells", "0")
    assert "at least 2 samples" in one_line(proc, "arm-study")


def test_too_long_for_memory_is_refused_with_the_estimate(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    proc = tool("arm_controller.cli.experiment", "--engine", "inprocess", "--no-progress", "--duration", "1e12")
    line = one_line(proc, "arm-experiment")
    assert "10,000,000,000,000,000 steps" in line and "of memory" in line and "available" in line
    # The estimate is the measured per-step figure times the steps, against MemAvailable.
    steps = 1_000_000  # 100 s: about 0.7 GB in process, 2.2 GB reading a graph run back
    need = budget.memory_estimate("inprocess", steps)
    assert need == int(budget.MARGIN * (budget.INPROCESS_FIXED_BYTES + budget.INPROCESS_BYTES_PER_STEP * steps))
    monkeypatch.setattr(budget, "memory_available", lambda: need - 1)
    with pytest.raises(ConfigError, match="of memory"):
        experiment.plan(_args("--controllers", "pid", "--duration", "100"))
    monkeypatch.setattr(budget, "memory_available", lambda: need + 1)
    assert len(experiment.plan(_args("--controllers", "pid", "--duration", "100"))) == 2
    # A graph run needs more: it reads the bag back.
    monkeypatch.setattr(budget, "memory_available", lambda: need + 1)
    with pytest.raises(ConfigError, match="graph engine"):
        experiment.plan(experiment.build_parser().parse_args(["--controllers", "pid", "--duration", "100"]))
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_too_long_for_the_disk_is_refused_and_creates_nothing(monkeypatch, tmp_path):
    out = tmp_path / "out" / "deeper"
    argv = ["--engine", "graph", "--controllers", "pid,nftsmc", "--duration", "10", "--output-dir", str(out)]
    need = budget.disk_estimate([100_000] * 4)  # 4 bags of 10 s, about 220 MB
    assert need > 4 * 100_000 * budget.BAG_BYTES_PER_STEP
    monkeypatch.setattr(budget, "disk_free", lambda path: need - 1)
    with pytest.raises(ConfigError) as info:
        experiment.plan(experiment.build_parser().parse_args(argv))
    text = str(info.value)
    assert "4 bag(s) of 100,000 steps" in text and "on disk" in text and str(tmp_path) in text, text
    assert not (tmp_path / "out").exists()  # a refused plan creates nothing
    monkeypatch.setattr(budget, "disk_free", lambda path: need + 1)
    specs = experiment.plan(experiment.build_parser().parse_args(argv))
    assert {s.output_dir for s in specs} == {out} and out.is_dir()  # parents created


def test_real_free_space_figure_is_the_output_disk():
    assert budget.disk_free(Path("/tmp/does/not/exist")) == shutil.disk_usage("/tmp").free
    available = budget.memory_available()
    assert available is not None and available > 0


def test_study_bounds(tmp_path):
    settings = study_plan.Settings(seeds=2, duration=1e5, out=tmp_path, jobs=2, graph_cells=0)
    with pytest.raises(ConfigError, match=r"--duration.*\(2 at once\) of 1,000,000,000 steps"):
        study_plan.check_budget(settings, 64 * 2**30, 10**12)
    many = study_plan.Settings(seeds=10**8, duration=0.2, out=tmp_path, jobs=2, graph_cells=0)
    with pytest.raises(ConfigError, match=r"--seeds.*5,500,000,000 runs"):
        study_plan.check_budget(many, 64 * 2**30, 10**12)  # refused before building 4.7e9 tasks
    small = study_plan.Settings(seeds=2, duration=0.2, out=tmp_path, jobs=2, graph_cells=1, graph_duration=10.0)
    study_plan.check_budget(small, 64 * 2**30, 10**12)
    with pytest.raises(ConfigError, match=r"--graph-duration.*on disk"):
        study_plan.check_budget(small, 64 * 2**30, 10**6)


# --- output directories ----------------------------------------------------------------------


class _SameSecond(datetime):
    @classmethod
    def now(cls, tz=None):  # type: ignore[override]
        return cls(2026, 1, 2, 3, 4, 5)


def test_two_plans_in_the_same_second_get_their_own_directories(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(experiment, "datetime", _SameSecond)
    argv = ["--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01"]
    dirs = [experiment.plan(experiment.build_parser().parse_args(argv))[0].output_dir for _ in range(3)]
    assert dirs == [Path("runs/20260102-030405"), Path("runs/20260102-030405-2"), Path("runs/20260102-030405-3")]
    assert all((tmp_path / d).is_dir() and not any((tmp_path / d).iterdir()) for d in dirs)


def test_new_run_dir_never_reuses_an_existing_directory(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep").write_text("an earlier run")
    got = paths.new_run_dir(tmp_path, "x")
    assert got == tmp_path / "x-2" and not any(got.iterdir())
    assert (tmp_path / "x" / "keep").read_text() == "an earlier run"


def test_concurrent_invocations_never_share_a_directory(tmp_path):
    """Several processes creating the same stamp at once each get a distinct directory."""
    code = ("import sys; from pathlib import Path; from arm_controller.paths import new_run_dir; "
            "print(new_run_dir(Path(sys.argv[1]), 'same'))")
    procs = [subprocess.Popen([PY, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True) for _ in range(4)]
    made = [p.communicate(timeout=WAIT)[0].strip() for p in procs]
    assert len(set(made)) == 4 and all(Path(m).is_dir() for m in made), made


def test_explicit_output_dir_holding_a_planned_run_is_refused(tmp_path):
    (tmp_path / "pid-periodic").mkdir()
    argv = ["--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01", "--output-dir", str(tmp_path)]
    with pytest.raises(ConfigError, match="already holds run pid-periodic"):
        experiment.plan(experiment.build_parser().parse_args(argv))
    with pytest.raises(ConfigError, match="the inprocess engine writes no files"):
        experiment.plan(_args("--output-dir", str(tmp_path)))


# --- environment faults: bad output paths, closed stdout -----------------------------------------


def _bad_places(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a directory")
    return {
        "a file": (a_file, "it is a file"),
        "under a file": (a_file / "runs", "Not a directory"),
        "read-only (sysfs, refused even to root)": (Path("/sys/arm-controller-test"), "cannot be written"),
        "uncreatable (/proc)": (Path("/proc/arm-controller-test/runs"), "cannot be written"),
    }


def test_bad_output_paths_are_one_line_exit_2_before_any_run(tmp_path):
    for what, (path, fragment) in _bad_places(tmp_path).items():
        started = time.monotonic()
        proc = tool("arm_controller.cli.experiment", "--engine", "composed", "--controllers", "pid",
                    "--trajectories", "periodic", "--duration", "0.01", "--no-progress", "--output-dir", str(path))
        line = one_line(proc, "arm-experiment")
        assert "--output-dir" in line and str(path) in line and fragment in line, (what, line)
        assert "bags go to" not in proc.stderr  # refused in plan(), nothing started
        assert time.monotonic() - started < 20
        with pytest.raises(ConfigError):
            study_cli.check_output(path)
    proc = tool("arm_controller.cli.study", "--quick", "--graph-cells", "0", "--out", str(tmp_path / "a-file"))
    line = one_line(proc, "arm-study")
    assert "--out" in line and "it is a file" in line and "runs of" not in proc.stderr


@pytest.mark.parametrize(("module", "prog", "args"), [
    ("arm_controller.cli.experiment", "arm-experiment",
     ["--engine", "inprocess", "--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01",
      "--no-progress"]),
    ("arm_controller.cli.study", "arm-study", ["--quick", "--graph-cells", "0", "--out", "{tmp}/study"]),
    ("arm_controller.cli.gains", "arm-gains", ["--trajectories", "periodic"]),
])
def test_closed_stdout_is_one_line_exit_2(tmp_path, module, prog, args):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    line = one_line(tool(module, *argv, shell_suffix=">&-"), prog)
    assert "standard output is closed" in line
    assert not (tmp_path / "study").exists()  # refused before any work


@pytest.mark.parametrize(("module", "prog", "args"), [
    ("arm_controller.cli.experiment", "arm-experiment",
     ["--engine", "inprocess", "--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01",
      "--no-progress", "--format", "json"]),
    ("arm_controller.cli.gains", "arm-gains", ["--trajectories", "periodic"]),
])
def test_stdout_closed_by_the_reader_is_one_line_exit_2(module, prog, args):
    proc = subprocess.Popen([PY, "-m", module, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # like `| head -c0`: the reader is gone before the results
    err = proc.stderr.read()
    assert proc.wait(timeout=WAIT * 3) == 2, err
    lines = output_lines(err)
    assert "Traceback" not in err and len(lines) == 1 and lines[0].startswith(f"{prog}: "), err
    assert "standard output" in lines[0]


def test_gains_bad_input_is_one_line():
    assert "'circle'" in one_line(tool("arm_controller.cli.gains", "--trajectories", "circle"), "arm-gains")
    assert "[1, 1000]" in one_line(tool("arm_controller.cli.gains", "--delay", "0"), "arm-gains")


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    for entry in Path("/proc").iterdir():  # zombies awaiting their reaper do not count
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(stat[2]) == pgid and stat[0] != "Z":
                return True
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP, signal.SIGTERM])
def test_study_stops_its_workers_on_a_signal_to_the_group(tmp_path, sig):
    """Ctrl-C (SIGINT), a closed terminal (SIGHUP) or SIGTERM reach the whole group: the study
    ends with one line and 128 + N, its worker processes with it, no traceback from any."""
    err = tmp_path / "err"
    with err.open("w") as handle:
        proc = subprocess.Popen([PY, "-m", "arm_controller.cli.study", "--seeds", "2", "--duration", "1", "--jobs", "2",
                                 "--graph-cells", "0", "--out", str(tmp_path / "out")],
                                stdout=subprocess.DEVNULL, stderr=handle, start_new_session=True)
    try:
        deadline = time.monotonic() + WAIT
        while "runs, " not in err.read_text():  # the workers are running
            assert proc.poll() is None and time.monotonic() < deadline, err.read_text()
            time.sleep(0.05)
        sent = time.monotonic()
        os.killpg(proc.pid, sig)
        assert proc.wait(timeout=10) == 128 + sig, err.read_text()
        while _group_alive(proc.pid):
            assert time.monotonic() - sent < 2.0, "a worker outlived the study by 2 s"
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = err.read_text()
    assert "Traceback" not in text and "Process SpawnPoolWorker" not in text, text
    assert text.strip().splitlines()[-1] == f"arm-study: interrupted by {sig.name}", text
    assert not (tmp_path / "out").exists()
