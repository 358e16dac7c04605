"""package.xml declares what the code imports, each with its rosdep key, and nothing else.

rosdep installs exactly what package.xml names, so an import without a key is a module
missing in a ROS 2 workspace (the recorder dying with ``No module named 'rosbags'``), and
a key without an import is something installed for nothing. The imports are read with
``ast`` from the installed code (``arm_sim/``, ``arm_controller/``, ``launch/``), plus the
message packages the recorder imports by type name (``JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"``);
the tests' own imports must be exec or test dependencies. The PyPI-only keys (``-pip``)
are defined in ``rosdep.yaml`` for machines whose rosdep database lacks them.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = next(p for p in Path(__file__).resolve().parents if (p / "package.xml").is_file())
INSTALLED_CODE = ("arm_sim", "arm_controller", "launch")
TEST_CODE = ("test", "conftest.py")

# Top-level import -> its rosdep key. ROS packages are their own key; Python libraries
# use the python3-* keys of rosdep's database, PyPI-only ones a python3-<name>-pip key.
IMPORT_KEYS = {
    "ament_index_python": "ament_index_python",
    "arm_msgs": "arm_msgs",
    "diagnostic_msgs": "diagnostic_msgs",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "lifecycle_msgs": "lifecycle_msgs",
    "rcl_interfaces": "rcl_interfaces",
    "rclpy": "rclpy",
    "rosgraph_msgs": "rosgraph_msgs",
    "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs",
    "tf2_msgs": "tf2_msgs",
    "trajectory_msgs": "trajectory_msgs",
    "matplotlib": "python3-matplotlib",
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "pytest": "python3-pytest",
    "rosbags": "python3-rosbags-pip",
    "mcap": "python3-mcap-pip",
    "mcap_ros2": "python3-mcap-ros2-support-pip",
    "numba": "python3-numba-pip",
    "optuna": "python3-optuna-pip",
    "distributed": "python3-distributed-pip",
    "psycopg": "python3-psycopg-pip",
    "foxglove": "python3-foxglove-sdk-pip",
    "websockets": "python3-websockets-pip",
    "pinocchio": "pinocchio",
    "sqlalchemy": "python3-sqlalchemy",
}
# NAME_TYPE = "pkg/msg/Type" (wire): a message package the recorder imports by name at run time.
MSG_TYPE = re.compile(r"([a-z][a-z0-9_]*)/msg/[A-Z][A-Za-z0-9]*")


def _python_files(names: tuple[str, ...]) -> list[Path]:
    files: list[Path] = []
    for name in names:
        path = REPO / name
        files.extend(sorted(path.rglob("*.py")) if path.is_dir() else [path])
    return files


def _local_modules() -> set[str]:
    """Modules of this repository: its packages, the test helpers, the benchmarks."""
    local = {p.name for p in REPO.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    local |= {p.stem for p in (REPO / "test").rglob("*.py")}
    return local | {"bench", "conftest"}


def _message_packages(tree: ast.Module) -> set[str]:
    """Packages of the module-level ``*_TYPE = "pkg/msg/Type"`` constants."""
    found: set[str] = set()
    for node in tree.body:
        if not (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)):
            continue
        value = node.value.value if isinstance(node.value, ast.Constant) else None
        if node.targets[0].id.endswith("_TYPE") and isinstance(value, str) and (match := MSG_TYPE.fullmatch(value)):
            found.add(match.group(1))
    return found


def imports(names: tuple[str, ...]) -> dict[str, set[str]]:
    """Top-level third-party modules imported (or named as message types) -> the files doing it."""
    found: dict[str, set[str]] = {}
    local = _local_modules()
    for path in _python_files(names):
        tree = ast.parse(path.read_text(), filename=str(path))
        modules: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules.add(node.module.split(".")[0])
        modules |= _message_packages(tree)
        for module in modules - local - set(sys.stdlib_module_names):
            found.setdefault(module, set()).add(str(path.relative_to(REPO)))
    return found


def _keys(found: dict[str, set[str]]) -> set[str]:
    unknown = {m: sorted(files) for m, files in found.items() if m not in IMPORT_KEYS}
    assert not unknown, f"imports without a rosdep key in IMPORT_KEYS (add the key here and to package.xml): {unknown}"
    return {IMPORT_KEYS[m] for m in found}


def _declared() -> tuple[set[str], set[str], set[str]]:
    """exec, test and build dependencies of package.xml (format 3: <depend> counts as all)."""
    root = ET.parse(REPO / "package.xml").getroot()

    def keys(*tags: str) -> set[str]:
        return {(e.text or "").strip() for tag in tags for e in root.iter(tag)}

    build = keys("build_depend", "buildtool_depend", "build_export_depend", "depend")
    return keys("exec_depend", "depend"), keys("test_depend", "depend"), build


def test_scan_sees_imports_and_message_types() -> None:
    """The scan finds what the code plainly uses (else the comparisons below prove nothing)."""
    found = imports(INSTALLED_CODE)
    assert "arm_controller/nodes/recorder_node.py" in found["rosbags"]
    assert "launch/arm_experiment.launch.py" in found["launch_ros"]
    # arm_msgs is imported by the controller and, by type name only, by the recorder (wire).
    assert any(f.startswith("arm_controller/wire") for f in found["arm_msgs"]), found["arm_msgs"]
    assert not {"arm_controller", "arm_sim", "os", "json"} & set(found)


def test_exec_depends_are_the_imports_of_the_installed_code() -> None:
    exec_depends, _, build = _declared()
    needed = _keys(imports(INSTALLED_CODE))
    assert needed - exec_depends == set(), "imported but not an exec_depend of package.xml"
    assert exec_depends - needed == set(), "an exec_depend of package.xml that nothing imports"
    assert build == set(), "an ament_python package builds with setuptools alone"


def test_test_depends_are_the_further_imports_of_the_tests() -> None:
    exec_depends, test_depends, _ = _declared()
    needed = _keys(imports(TEST_CODE)) - exec_depends
    assert needed - test_depends == set(), "imported by the tests but neither an exec_depend nor a test_depend"
    assert test_depends - needed == set(), "a test_depend of package.xml that no test imports"
    assert not test_depends & exec_depends


def test_pip_keys_are_defined_and_pinned() -> None:
    """Every -pip key of package.xml is in rosdep.yaml, naming a package requirements.txt pins."""
    exec_depends, test_depends, _ = _declared()
    pip_keys = {k for k in exec_depends | test_depends if k.endswith("-pip")}
    rules = yaml.safe_load((REPO / "rosdep.yaml").read_text())
    assert set(rules) == pip_keys
    pinned = {}
    for raw in (REPO / "requirements.txt").read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pinned[re.sub(r"[-_.]+", "-", name).lower()] = version
    for key, platforms in rules.items():
        assert set(platforms) >= {"ubuntu", "debian"}, key
        for platform, rule in platforms.items():
            packages = rule["pip"]["packages"]
            assert len(packages) == 1, (key, platform)
            assert packages[0].lower() in pinned, f"{key}: {packages[0]} is not pinned in requirements.txt"
            assert key == f"python3-{packages[0].lower()}-pip", f"{key} is not named after {packages[0]}"


def test_an_import_without_a_key_fails_naming_it() -> None:
    with pytest.raises(AssertionError, match=r"'scipy': \['arm_sim/x.py'\]"):
        _keys({"numpy": {"arm_sim/y.py"}, "scipy": {"arm_sim/x.py"}})
