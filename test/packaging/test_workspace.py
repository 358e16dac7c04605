"""A ROS 2 workspace made as docs/workspace.md says, from a clone of HEAD.

The venv stands for the ROS 2 installation (what ``source /opt/ros/<distro>/setup.bash``
sets: ``AMENT_PREFIX_PATH``, ``CMAKE_PREFIX_PATH``, ``PATH``, ``LD_LIBRARY_PATH``); colcon
is the PyPI one. The commands are read from that page's code block and run as written:
``git clone`` (the URL placeholder replaced by this repository), the ``colcon build``
line exactly, ``source install/setup.bash``; ``ros2 run`` is done as ros2cli does it
(ament index lookup, exec of ``<prefix>/lib/<pkg>/<exe>``). This machine has no rosdep
database, so rosdep gets a private one holding only ``rosdep.yaml``, and ``rosdep keys``
is run with the page's paths instead of ``rosdep install``. The clone holds the
committed HEAD: uncommitted changes are not tested here.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from ros2_run import PACKAGE, REPO, run, setup_py_entry_points, start_and_interrupt

VENV = Path(sys.prefix)
WORKSPACE_SECTION = "## Build and run"  # of docs/workspace.md, the page the README links
URL_PLACEHOLDER = "<url-of-this-repository>"
CLONE_DIR = Path("src") / PACKAGE
BUILD_TIMEOUT = 600.0
TOOL_TIMEOUT = 60.0
TOOLS = setup_py_entry_points("TOOLS")

pytestmark = pytest.mark.skipif(not (VENV / "bin" / "colcon").exists(), reason="colcon is not installed")


def readme_commands() -> list[list[str]]:
    """The shell commands of the workspace page's code block, split as the shell would."""
    text = (REPO / "docs" / "workspace.md").read_text()
    assert f"\n{WORKSPACE_SECTION}\n" in text, f"docs/workspace.md has no section {WORKSPACE_SECTION!r}"
    section = text.split(f"\n{WORKSPACE_SECTION}\n", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block, f"no bash code block in {WORKSPACE_SECTION!r}"
    return [words for line in block.group(1).splitlines() if (words := shlex.split(line, comments=True))]


def readme_command(*head: str) -> list[str]:
    """The one workspace-page command starting with the words ``head``."""
    found = [c for c in readme_commands() if tuple(c[: len(head)]) == head]
    assert len(found) == 1, f"docs/workspace.md: {len(found)} commands start with {' '.join(head)!r}"
    return found[0]


def _option_values(cmd: list[str], option: str) -> list[str]:
    """The values after ``option`` up to the next option."""
    values = cmd[cmd.index(option) + 1 :]
    return values[: next((i for i, v in enumerate(values) if v.startswith("-")), len(values))]


def underlay_env(home: Path) -> dict[str, str]:
    """The environment of a shell that sourced the ROS 2 installation (here: the venv)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("COLCON_", "AMENT_", "ROS_"))}
    env.pop("PYTHONPATH", None)
    site = VENV / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    # The wheels' bootstrapper would re-exec every Python with these directories in a random
    # order (a set); a sourced installation gives a fixed order, overlays first.
    libs = [str(VENV / "lib"), *sorted(str(p) for p in site.glob("ros_*.libs"))]
    env.update(
        AMENT_PREFIX_PATH=str(VENV),
        CMAKE_PREFIX_PATH=str(VENV),
        PATH=os.pathsep.join([str(VENV / "bin"), env.get("PATH", "")]),
        LD_LIBRARY_PATH=os.pathsep.join(libs),
        _ROS_WHEELS_BOOTSTRAP_COMPLETE="1",
        COLCON_HOME=str(home / "colcon_home"),  # no user defaults or mixins
        ROS_HOME=str(home / "ros_home"),
        PYTHONDONTWRITEBYTECODE="1",
    )
    return env


@dataclass(frozen=True)
class Workspace:
    """A built workspace: its root, the underlay environment, the one after sourcing it."""

    root: Path
    underlay: dict[str, str]
    sourced: dict[str, str]

    @property
    def install(self) -> Path:
        """The colcon install base."""
        return self.root / "install"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Workspace:
    """Clone HEAD into ws/src/arm_controller, build with the workspace page's command, source it."""
    home = tmp_path_factory.mktemp("workspace")
    root = home / "arm_ws"
    (root / "src").mkdir(parents=True)
    env = underlay_env(home)

    clone = readme_command("git", "clone")
    assert clone[2:] == [URL_PLACEHOLDER, str(CLONE_DIR)], clone
    result = run([*clone[:2], str(REPO), *clone[3:]], cwd=root, env=env, timeout=120.0)
    assert result.returncode == 0, result.stdout
    head = run(["git", "rev-parse", "HEAD"], cwd=root / CLONE_DIR, env=env, timeout=30.0).stdout.strip()
    assert head == run(["git", "rev-parse", "HEAD"], cwd=REPO, env=env, timeout=30.0).stdout.strip()

    build = readme_command("colcon", "build")
    started = time.monotonic()
    result = run(build, cwd=root, env=env, timeout=BUILD_TIMEOUT)
    print(f"{shlex.join(build)}: {time.monotonic() - started:.1f} s")
    assert result.returncode == 0, result.stdout[-4000:]
    assert re.search(r"^Summary: 2 packages finished", result.stdout, re.M), result.stdout[-4000:]

    source = readme_command("source", "install/setup.bash")
    script = f"{shlex.join(source)} && env -0"
    dump = subprocess.run(["bash", "-c", script], cwd=root, env=env, capture_output=True, timeout=60.0, check=True)
    sourced = dict(item.split("=", 1) for item in dump.stdout.decode().split("\0") if "=" in item)
    return Workspace(root, env, sourced)


def test_readme_names_both_packages_for_rosdep_and_colcon() -> None:
    """rosdep and colcon get the same paths: the workspace's src and the nested arm_msgs."""
    rosdep = readme_command("PIP_BREAK_SYSTEM_PACKAGES=1", "rosdep", "install")
    colcon = readme_command("colcon", "build")
    paths = _option_values(colcon, "--base-paths")
    assert paths == ["src", str(CLONE_DIR / "arm_msgs")]
    assert _option_values(rosdep, "--from-paths") == paths
    assert {"--ignore-src", "-y"} <= set(rosdep)
    # Every other command the section shows, in order.
    firsts = [c[0] if c[0] != "PIP_BREAK_SYSTEM_PACKAGES=1" else c[1] for c in readme_commands()]
    assert firsts == [
        "source", "mkdir", "git", "echo", "rosdep", "rosdep", "colcon", "source", "ros2", "ros2", "arm-score"
    ]  # fmt: skip


def test_colcon_builds_both_packages_from_the_clone(workspace: Workspace) -> None:
    install = workspace.install
    assert sorted(p.name for p in install.iterdir() if p.is_dir()) == ["arm_controller", "arm_msgs"]
    assert (install / "arm_msgs" / "lib" / "libarm_msgs__rosidl_typesupport_c.so").is_file()
    prefix = install / PACKAGE
    for name in [*setup_py_entry_points("NODES"), *TOOLS]:
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    share = prefix / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").is_file()
    installed = {p.name for p in (share / PACKAGE / "config").glob("*.yaml")}
    assert installed == {p.name for p in (REPO / "config").glob("*.yaml")}
    assert (share / PACKAGE / "launch" / "arm_experiment.launch.py").is_file()
    # The user's top level is untouched: nothing was built in the clone.
    status = run(["git", "status", "--porcelain", "--ignored"], cwd=workspace.root / CLONE_DIR,
                 env=workspace.underlay, timeout=30.0)  # fmt: skip
    assert status.stdout == "", status.stdout


def test_plain_colcon_sees_only_the_outer_package(workspace: Workspace) -> None:
    """Why the workspace page names arm_msgs: colcon does not enter a package's folder."""
    colcon = str(VENV / "bin" / "colcon")
    plain = run([colcon, "--log-base", os.devnull, "list", "--names-only", "--base-paths", "src"],
                cwd=workspace.root, env=workspace.underlay, timeout=60.0)  # fmt: skip
    assert plain.stdout.split() == [PACKAGE], plain.stdout


def test_plain_colcon_build_with_the_readme_workspace_defaults(workspace: Workspace) -> None:
    """The workspace page's colcon_defaults.yaml in the workspace root: `colcon build` alone builds both."""
    section = (REPO / "docs" / "workspace.md").read_text().split(f"\n{WORKSPACE_SECTION}\n", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```yaml\n(.*?)```", section, re.S)
    assert block, "no colcon_defaults.yaml block in docs/workspace.md"
    defaults = yaml.safe_load(textwrap.dedent(block.group(1)))
    paths = _option_values(readme_command("colcon", "build"), "--base-paths")
    assert defaults == {"build": {"base-paths": paths}, "test": {"base-paths": paths}}
    (workspace.root / "colcon_defaults.yaml").write_text(yaml.safe_dump(defaults))
    try:
        result = run([str(VENV / "bin" / "colcon"), "build"], cwd=workspace.root, env=workspace.underlay,
                     timeout=BUILD_TIMEOUT)  # fmt: skip
    finally:
        (workspace.root / "colcon_defaults.yaml").unlink()
    assert result.returncode == 0, result.stdout[-4000:]
    assert re.search(r"^Summary: 2 packages finished", result.stdout, re.M), result.stdout[-4000:]


def test_node_runs_from_install_through_the_ament_index(workspace: Workspace, tmp_path: Path) -> None:
    """`ros2 run arm_controller nftsmc_arbnn` after sourcing: the workspace's code and arm_msgs."""
    ros2_run = readme_command("ros2", "run")
    assert ros2_run[2] == PACKAGE
    env = workspace.sourced
    code = (
        "import sys; from ament_index_python.packages import get_package_prefix; import arm_controller, arm_msgs; "
        "print(get_package_prefix(sys.argv[1])); print(arm_controller.__file__); print(arm_msgs.__file__)"
    )
    lookup = run([sys.executable, "-c", code, PACKAGE], cwd=tmp_path, env=env, timeout=60.0)
    assert lookup.returncode == 0, lookup.stdout
    prefix, controller_module, msgs_module = (Path(line) for line in lookup.stdout.split()[-3:])
    assert prefix == workspace.install / PACKAGE
    assert controller_module.is_relative_to(prefix)
    assert msgs_module.is_relative_to(workspace.install / "arm_msgs")

    maps: list[str] = []
    start_and_interrupt(prefix / "lib" / PACKAGE / ros2_run[3], env, tmp_path / "node.log", maps)
    loaded = [m for m in maps if "arm_msgs" in Path(m).name]
    assert loaded, "the node loaded no arm_msgs library"
    assert all(Path(m).is_relative_to(workspace.install / "arm_msgs") for m in loaded), loaded
    print("arm_msgs libraries loaded:", *loaded, sep="\n  ")


def test_tools_are_on_path_after_sourcing(workspace: Workspace, tmp_path: Path) -> None:
    env = workspace.sourced
    assert "arm-score" in TOOLS and "arm-tune" in TOOLS and len(TOOLS) == 8
    bin_dir = workspace.install / PACKAGE / "bin"
    assert sorted(p.name for p in bin_dir.iterdir()) == sorted(TOOLS)
    for tool in TOOLS:
        found = shutil.which(tool, path=env["PATH"])
        assert found == str(bin_dir / tool), (tool, found)
        assert Path(found).resolve() == workspace.install / PACKAGE / "lib" / PACKAGE / tool
    # Nodes are for `ros2 run`, not PATH.
    assert shutil.which("controller", path=env["PATH"]) is None
    # Each tool runs from PATH, with the workspace's code.
    procs = {t: subprocess.Popen([t, "--help"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT) for t in TOOLS}  # fmt: skip
    for tool, proc in procs.items():
        out, _ = proc.communicate(timeout=TOOL_TIMEOUT)
        assert proc.returncode == 0 and out.decode().startswith(f"usage: {tool}"), (tool, out.decode())
    # The workspace page's arm-score line, on no bag yet: exit 2 and one line naming the path.
    score = readme_command("arm-score")
    result = run(score, cwd=tmp_path, env=env, timeout=TOOL_TIMEOUT)
    assert result.returncode == 2, result.stdout
    assert score[1] in result.stdout and "Traceback" not in result.stdout, result.stdout


def test_graph_run_and_score_from_path(workspace: Workspace, tmp_path: Path) -> None:
    """A short graph run by arm-experiment from PATH (its own leased domain), then the page's arm-score line."""
    env = workspace.sourced
    score = readme_command("arm-score")
    controller, trajectory = score[1].split("-")  # the bag name the workspace page's launch line gives
    experiment = ["arm-experiment", "--engine", "graph", "--controllers", controller, "--trajectories", trajectory,
                  "--duration", "0.02", "--output-dir", str(tmp_path), "--format", "json"]  # fmt: skip
    ran = run(experiment, cwd=tmp_path, env=env, timeout=120.0)
    assert ran.returncode == 0, ran.stdout
    (recorded,) = json.loads(ran.stdout[ran.stdout.index("{"):])["runs"]
    assert recorded["steps"] == 200 and Path(recorded["bag"]) == tmp_path / score[1]
    scored = run(score, cwd=tmp_path, env=env, timeout=TOOL_TIMEOUT)
    assert scored.returncode == 0, scored.stdout
    assert "Table 2" in scored.stdout and "PID" in scored.stdout, scored.stdout


# -- rosdep -----------------------------------------------------------------------------------


def _package_keys(package_xml: Path) -> set[str]:
    root = ET.parse(package_xml).getroot()
    tags = ("depend", "build_depend", "buildtool_depend", "build_export_depend", "exec_depend", "test_depend")
    return {(e.text or "").strip() for tag in tags for e in root.iter(tag)}


@pytest.fixture(scope="module")
def rosdep_env(workspace: Workspace, tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """A rosdep whose only source is the clone's rosdep.yaml, and no ROS distribution."""
    home = tmp_path_factory.mktemp("rosdep")
    (home / "sources.list.d").mkdir()
    rules = workspace.root / CLONE_DIR / "rosdep.yaml"
    (home / "sources.list.d" / "50-arm-controller.list").write_text(f"yaml {rules.as_uri()}\n")
    (home / "index.yaml").write_text("%YAML 1.1\n---\ndistributions: {}\ntype: index\nversion: 4\n")
    env = {k: v for k, v in workspace.underlay.items() if k not in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    env.update(ROSDEP_SOURCE_PATH=str(home / "sources.list.d"), ROSDISTRO_INDEX_URL=(home / "index.yaml").as_uri(),
               ROS_HOME=str(home / "ros_home"), ROS_PYTHON_VERSION="3", ROS_DISTRO="kilted")  # fmt: skip
    update = run([str(VENV / "bin" / "rosdep"), "update"], cwd=workspace.root, env=env, timeout=60.0)
    assert update.returncode == 0 and f"Hit {rules.as_uri()}" in update.stdout, update.stdout
    return env


def test_rosdep_takes_arm_msgs_from_the_workspace(workspace: Workspace, rosdep_env: dict[str, str]) -> None:
    """The workspace page's rosdep paths: every key of both packages, arm_msgs satisfied from source."""
    rosdep = readme_command("PIP_BREAK_SYSTEM_PACKAGES=1", "rosdep", "install")
    paths = _option_values(rosdep, "--from-paths")
    keys = run([str(VENV / "bin" / "rosdep"), "keys", "--from-paths", *paths, "--ignore-src"],
               cwd=workspace.root, env=rosdep_env, timeout=60.0)  # fmt: skip
    assert keys.returncode == 0, keys.stdout
    clone = workspace.root / CLONE_DIR
    expected = (_package_keys(clone / "package.xml") | _package_keys(clone / "arm_msgs" / "package.xml")) - {"arm_msgs"}
    assert set(keys.stdout.split()) == expected
    # With `src` alone rosdep does not find arm_msgs and asks for it as a system dependency.
    plain = run([str(VENV / "bin" / "rosdep"), "keys", "--from-paths", "src", "--ignore-src"],
                cwd=workspace.root, env=rosdep_env, timeout=60.0)  # fmt: skip
    assert "arm_msgs" in plain.stdout.split(), plain.stdout


@pytest.mark.parametrize("os_name", ["ubuntu:noble", "debian:bookworm"])
def test_rosdep_resolves_every_key_of_rosdep_yaml(
    workspace: Workspace, rosdep_env: dict[str, str], os_name: str
) -> None:
    rules = yaml.safe_load((workspace.root / CLONE_DIR / "rosdep.yaml").read_text())
    for key in rules:
        result = run([str(VENV / "bin" / "rosdep"), "resolve", key, f"--os={os_name}"],
                     cwd=workspace.root, env=rosdep_env, timeout=60.0)  # fmt: skip
        assert result.returncode == 0, result.stdout
        lines = [line for line in result.stdout.splitlines() if not line.startswith("WARNING")]
        (package,) = rules[key][os_name.split(":", maxsplit=1)[0]]["pip"]["packages"]
        assert lines == ["#pip", package], (key, result.stdout)
