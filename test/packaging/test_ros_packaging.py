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
from pathlib import Path

import pytest
from ros2_run import PACKAGE, REPO, setup_py_entry_points, start_and_interrupt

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

