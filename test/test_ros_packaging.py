"""The package as ROS 2 tools see it: colcon build, `ros2 run` lookup, the launch file.

ros2cli and launch are not installable here (docs/ros2-from-pypi.md), so `ros2 run`
is done exactly as it does it: ``get_package_prefix(pkg)`` from ament_index_python, then
exec ``<prefix>/lib/<pkg>/<executable>``.

The colcon build selects only ``arm_controller`` (``--packages-select``) and takes
``arm_msgs`` from the venv prefix, where ``make setup`` installed it: an overlay with a
second arm_msgs would mix two builds of its typesupport libraries in one process.
"""

from __future__ import annotations

import ast
import contextlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arm_controller.isolation import DomainLease
from arm_controller.processes import ManagedProcess

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
PACKAGE = "arm_controller"
LAUNCH_FILE = REPO / "launch" / "arm_experiment.launch.py"
BUILD_TIMEOUT = 300.0
NODE_TIMEOUT = 60.0
READY_LINE = "controller 'nftsmc_arbnn' ready"


def _setup_py_entry_points(variable: str) -> list[str]:
    """The console_scripts names listed in setup.py's ``variable`` (setup.py is not run)."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == variable for t in node.targets):
            return [spec.split("=", 1)[0].strip() for spec in ast.literal_eval(node.value)]
    raise AssertionError(f"setup.py defines no {variable}")


NODE_EXECUTABLES = _setup_py_entry_points("NODES")


def _colcon_env(home: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(VENV)
    env["CMAKE_PREFIX_PATH"] = str(VENV)
    env["PATH"] = f"{VENV / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("COLCON_DEFAULTS_FILE", None)
    env["COLCON_HOME"] = str(home)  # no user defaults or mixins
    return env


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess[str]:
    with ManagedProcess(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT) as proc:
        try:
            out, _ = proc.popen.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{' '.join(cmd)} did not finish within {timeout:g} s")
        return subprocess.CompletedProcess(cmd, proc.popen.returncode, out.decode(errors="replace"))


def _build_litter() -> dict[str, set[str]]:
    """What a build could leave in the repository: build/install/log entries, egg-info files."""
    found: dict[str, set[str]] = {}
    for name in ("build", "install", "log"):
        path = REPO / name
        found[name] = {p.name for p in path.iterdir()} if path.is_dir() else set()
    found["egg-info"] = {f"{p}:{p.stat().st_mtime_ns}" for p in REPO.glob("*.egg-info/*")}
    return found


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build --packages-select arm_controller`` into a temporary build/install base."""
    colcon = VENV / "bin" / "colcon"
    if not colcon.exists():
        pytest.fail(f"{colcon} missing: run `make setup`")
    work = tmp_path_factory.mktemp("colcon")
    before = _build_litter()
    started = time.monotonic()
    result = _run(
        [
            str(colcon), "--log-base", str(work / "log"), "build",
            "--base-paths", str(REPO),
            "--packages-select", PACKAGE,
            "--build-base", str(work / "build"),
            "--install-base", str(work / "install"),
            "--event-handlers", "console_direct-",
        ],
        cwd=work, env=_colcon_env(work / "colcon_home"), timeout=BUILD_TIMEOUT,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-4000:]
    assert "Summary: 1 package finished" in result.stdout, result.stdout[-4000:]
    print(f"colcon build: {time.monotonic() - started:.1f} s")
    assert _build_litter() == before, "colcon build left files in the repository"
    return work / "install"


def _ros2_run_prefix(ament_prefix_path: str, monkeypatch: pytest.MonkeyPatch) -> Path:
    """What `ros2 run` looks up: the package prefix from the ament index."""
    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv("AMENT_PREFIX_PATH", ament_prefix_path)
    return Path(get_package_prefix(PACKAGE))


def _start_and_interrupt(executable: Path, env: dict[str, str], log: Path) -> str:
    """Exec the node, wait for its ready line, SIGINT it; return its log (exit status 0 asserted)."""
    assert os.access(executable, os.X_OK), executable
    with DomainLease() as lease, ManagedProcess([str(executable)], env=lease.env(env), stdout=log, stderr=log) as proc:
        deadline = time.monotonic() + NODE_TIMEOUT
        while READY_LINE not in log.read_text(errors="replace"):
            assert proc.running(), f"{executable} exited with {proc.returncode}: {log.read_text(errors='replace')}"
            assert time.monotonic() < deadline, f"no ready line from {executable}: {log.read_text(errors='replace')}"
            time.sleep(0.05)
        code = proc.stop()  # SIGINT first, as Ctrl-C in `ros2 run`
    text = log.read_text(errors="replace")
    assert code == 0, f"{executable} exited with {code} on SIGINT: {text}"
    assert "Traceback" not in text, text
    return text


def _overlay_env(install: Path) -> dict[str, str]:
    """What sourcing install/setup.bash on top of the venv prefix sets for this package."""
    prefix = install / PACKAGE
    (site,) = (prefix / "lib").glob("python3*/site-packages")
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = f"{prefix}{os.pathsep}{VENV}"
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


# -- colcon ----------------------------------------------------------------------------------


def test_colcon_finds_both_packages(tmp_path: Path) -> None:
    """arm_msgs is nested in arm_controller's folder: colcon finds it only when named with --paths."""
    result = _run([str(VENV / "bin" / "colcon"), "--log-base", os.devnull, "list", "--paths", "arm_msgs", "."],
                  cwd=REPO, env=_colcon_env(tmp_path / "colcon_home"), timeout=60.0)
    assert result.returncode == 0, result.stdout
    found = {line.split()[0]: line.split()[-1] for line in result.stdout.splitlines() if line.strip()}
    assert found == {"arm_msgs": "(ros.ament_cmake)", "arm_controller": "(ros.ament_python)"}, result.stdout


@pytest.mark.slow
def test_colcon_build_installs_every_executable(colcon_install: Path) -> None:
    prefix = colcon_install / PACKAGE
    assert set(NODE_EXECUTABLES) == {"plant", "controller", "recorder", "live", "pid", "nftsmc", "nftsmc_tde",
                                     "nftsmc_arbnn"}
    for name in NODE_EXECUTABLES:
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    share = prefix / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").is_file()
    installed = {p.name for p in (share / PACKAGE / "config").glob("*.yaml")}
    assert installed == {p.name for p in (REPO / "config").glob("*.yaml")}
    assert (share / PACKAGE / "launch" / LAUNCH_FILE.name).is_file()


@pytest.mark.slow
def test_ros2_run_from_colcon_install(colcon_install: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = _overlay_env(colcon_install)
    prefix = _ros2_run_prefix(env["AMENT_PREFIX_PATH"], monkeypatch)
    assert prefix == colcon_install / PACKAGE
    # The overlay's copy of the package is the one imported, and its config comes from share/.
    check = _run(
        [sys.executable, "-c", "import arm_controller.paths as p; print(p.__file__); print(p.config_dir())"],
        cwd=tmp_path, env=env, timeout=60.0,
    )
    assert check.returncode == 0, check.stdout
    module_file, config = check.stdout.split()[-2:]
    assert Path(module_file).is_relative_to(prefix), check.stdout
    assert Path(config) == prefix / "share" / PACKAGE / "config", check.stdout
    _start_and_interrupt(prefix / "lib" / PACKAGE / "nftsmc_arbnn", env, tmp_path / "node.log")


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
    _start_and_interrupt(prefix / "lib" / PACKAGE / "nftsmc_arbnn", env, tmp_path / "node.log")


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

