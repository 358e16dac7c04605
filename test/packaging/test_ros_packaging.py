"""The package as ROS 2 tools see it: `ros2 run` lookup in the venv prefix, the launch file.

ros2cli and launch are not installable here (docs/ros2-from-pypi.md), so `ros2 run`
is done exactly as it does it (test/ros2_run.py). The colcon workspace, built from a
clone as docs/workspace.md says, is test/packaging/test_workspace.py.
"""

from __future__ import annotations

import ast
import contextlib
import os
import sys
import time
from pathlib import Path

import pytest
from ros2_run import NODE_TIMEOUT, PACKAGE, REPO, run, setup_py_entry_points, start_and_interrupt

from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.processes import ManagedProcess

VENV = Path(sys.prefix)
LAUNCH_FILE = REPO / "launch" / "arm_experiment.launch.py"
NODE_EXECUTABLES = setup_py_entry_points("NODES")


def _ros2_run_prefix(ament_prefix_path: str, monkeypatch: pytest.MonkeyPatch) -> Path:
    """What `ros2 run` looks up: the package prefix from the ament index."""
    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv("AMENT_PREFIX_PATH", ament_prefix_path)
    return Path(get_package_prefix(PACKAGE))


@pytest.mark.slow
def test_ros2_run_from_venv_prefix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`make setup` makes the venv an ament prefix holding lib/arm_controller/*."""
    assert (VENV / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    prefix = _ros2_run_prefix(str(VENV), monkeypatch)
    assert prefix == VENV
    for name in NODE_EXECUTABLES:
        assert (prefix / "lib" / PACKAGE / name).is_file(), name
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(VENV)
    env.pop("PYTHONPATH", None)
    start_and_interrupt(prefix / "lib" / PACKAGE / "nftsmc_arbnn", env, tmp_path / "node.log")


def _ros2_run_env() -> dict[str, str]:
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(VENV)
    env.pop("PYTHONPATH", None)
    return env


def test_ros2_run_switcher_refuses_a_bad_schedule_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    switcher = _ros2_run_prefix(str(VENV), monkeypatch) / "lib" / PACKAGE / "switcher"
    with DomainLease() as lease:
        done = run([str(switcher), "--ros-args", "-p", "schedule:=pid"], tmp_path, lease.env(_ros2_run_env()), 60.0)
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    assert done.returncode == 2 and len(lines) == 1, done.stdout
    assert "'schedule'" in lines[0] and "LAW:TIME" in lines[0], lines[0]


@pytest.mark.slow
def test_ros2_run_switcher_drives_the_laws_started_as_graph_md_says(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/graph.md's switching graph by hand: each law a lifecycle node, the switcher configures both and
    activates the first (no plant: the switch itself is test/integration/test_switching.py)."""
    lib = _ros2_run_prefix(str(VENV), monkeypatch) / "lib" / PACKAGE
    commands = {law: [str(lib / law), "--ros-args", "-r", f"__node:=controller_{law}", "-p", "autostart:=false",
                      "-p", "standby:=hot"] for law in ("pid", "nftsmc_arbnn")}
    commands["switcher"] = [str(lib / "switcher"), "--ros-args", "-p", "schedule:=pid:0,nftsmc_arbnn:3.0"]
    logs = {name: tmp_path / f"{name}.log" for name in commands}
    with DomainLease() as lease, contextlib.ExitStack() as stack:
        procs = {name: stack.enter_context(ManagedProcess(cmd, env=lease.env(_ros2_run_env()), stdout=logs[name],
                                                          stderr=logs[name]))
                 for name, cmd in commands.items()}
        deadline = time.monotonic() + NODE_TIMEOUT
        while "'pid' commands; switches: nftsmc_arbnn at 3 s" not in logs["switcher"].read_text(errors="replace"):
            for name, proc in procs.items():
                assert proc.running(), f"{name} exited with {proc.returncode}: {logs[name].read_text()}"
            assert time.monotonic() < deadline, {n: log.read_text(errors="replace") for n, log in logs.items()}
            time.sleep(0.1)
        codes = {name: proc.stop() for name, proc in procs.items()}
    text = {name: log.read_text(errors="replace") for name, log in logs.items()}
    assert codes == {"pid": 0, "nftsmc_arbnn": 0, "switcher": 0}, text
    assert "controller 'pid' ready: active, commanding" in text["pid"], text["pid"]
    assert "controller 'nftsmc_arbnn' configured" in text["nftsmc_arbnn"], text["nftsmc_arbnn"]
    assert "active" not in text["nftsmc_arbnn"].replace("inactive", ""), text["nftsmc_arbnn"]
    assert not any("Traceback" in t for t in text.values()), text


# -- launch file -------------------------------------------------------------------------------


def _launch_tree() -> ast.Module:
    assert LAUNCH_FILE.is_file()
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def _module_constants(tree: ast.Module) -> dict[str, object]:
    out: dict[str, object] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            with contextlib.suppress(ValueError):  # not a literal
                out[node.targets[0].id] = ast.literal_eval(node.value)
    return out


def _calls(tree: ast.Module, name: str) -> list[ast.Call]:
    return [
        n for n in ast.walk(tree)
        if isinstance(n, ast.Call) and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)
    ]  # fmt: skip


def _keyword(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def test_launch_file_names_executables_and_configs() -> None:
    tree = _launch_tree()
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    imports = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert {"launch.launch_description", "launch_ros.actions", "ament_index_python.packages"} <= imports
    assert "get_package_share_directory" in {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    constants = _module_constants(tree)

    # The `controller` argument: default nftsmc_arbnn, its choices the installed plugins (no list by hand).
    (argument,) = [c for c in _calls(tree, "DeclareLaunchArgument")
                   if isinstance(c.args[0], ast.Constant) and c.args[0].value == "controller"]
    default = _keyword(argument, "default_value")
    assert isinstance(default, ast.Name)
    assert constants[default.id] == "nftsmc_arbnn"
    assert "CONTROLLERS" not in constants
    assert "registry.controller_types" in ast.unparse(tree)
    controllers = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")

    # Three Node actions: plant, the generic controller (controller_type:=<controller>), recorder.
    nodes = _calls(tree, "Node")
    assert len(nodes) == 3
    executables: list[str] = []
    for node in nodes:
        exe = _keyword(node, "executable")
        package = _keyword(node, "package")
        assert isinstance(package, ast.Name) and constants[package.id] == PACKAGE
        assert isinstance(exe, ast.Constant), ast.dump(node)
        executables.append(exe.value)
    assert sorted(executables) == ["controller", "plant", "recorder"]
    for name in executables:
        assert name in NODE_EXECUTABLES
    (law,) = [n for n in nodes if ast.unparse(_keyword(n, "executable") or ast.Constant(None)) == "'controller'"]
    assert "'controller_type': controller" in ast.unparse(law)

    # Flow control on (the plant waits for the recorder), every node under the `namespace` argument.
    (plant,) = [n for n in nodes if ast.unparse(_keyword(n, "executable") or ast.Constant(None)) == "'plant'"]
    assert "'max_lead_steps': MAX_LEAD_STEPS" in ast.unparse(plant)
    assert 0 < int(constants["MAX_LEAD_STEPS"]) < 1000  # below the history depth
    for node in nodes:
        assert ast.unparse(_keyword(node, "namespace") or ast.Constant(None)) == "namespace"

    # use_sim_time true for the controller and the recorder.
    for node in nodes:
        exe = _keyword(node, "executable")
        params = ast.unparse(_keyword(node, "parameters") or ast.Constant(None))
        if not (isinstance(exe, ast.Constant) and exe.value == "plant"):
            assert "'use_sim_time': True" in params, params

    # Parameter files: plant.yaml and config/<controller>.yaml, all in the repo's config/.
    config = REPO / "config"
    assert (config / str(constants["PLANT_PARAMS"])).is_file()
    for name in controllers:
        assert (config / f"{name}.yaml").is_file(), name
    yaml_names = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and str(n.value).endswith(".yaml")}
    assert yaml_names <= {"plant.yaml", "model.yaml"}, yaml_names

