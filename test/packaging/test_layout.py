"""The package's rooms (docs/architecture.md, "The rooms"): import order, no cycles, ROS kept in nodes/.

Every import is read from the source (``ast``), including imports inside functions, so
a cycle hidden in a function body counts as one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("arm_sim", "arm_controller")
# Lowest first: a room imports only rooms before it in this list (and itself).
ROOMS = ("arm_sim", "core", "controllers", "wire", "bags", "analysis", "engines", "nodes", "study", "tuning", "cli")
# rclpy (and the ROS message packages) only in the adapters and the QoS profiles.
ROS_MODULES = ("rclpy", "sensor_msgs", "std_msgs", "rosgraph_msgs", "diagnostic_msgs", "rcl_interfaces", "arm_msgs",
               "trajectory_msgs", "lifecycle_msgs")
ROS_ALLOWED = ("arm_controller.nodes", "arm_controller.wire.qos")
# The nodes' own logic: no ROS in it nor in what it imports; the node modules beside it are the adapters.
NODES_ROS_FREE = ("arm_controller.nodes.control_loop", "arm_controller.nodes.controller_lifecycle",
                  "arm_controller.nodes.controller_messages", "arm_controller.nodes.plant.config",
                  "arm_controller.nodes.plant.guard", "arm_controller.nodes.plant.report",
                  "arm_controller.nodes.plant.startup")


def module_name(path: Path) -> str:
    """``arm_controller.bags.read`` for ``arm_controller/bags/read.py`` (packages without ``__init__``)."""
    name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    return name.removesuffix(".__init__")


def modules() -> dict[str, Path]:
    """Every module of the two packages."""
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imports(path: Path, known: set[str]) -> set[str]:
    """The project modules ``path`` imports anywhere in its body; ``from pkg import mod`` names ``pkg.mod``."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in known)
    return {m for m in found if m in known}


def room(module: str) -> str:
    """The room of a module: ``arm_sim``, a subpackage of arm_controller, or ``core`` (its top level)."""
    parts = module.split(".")
    if parts[0] == "arm_sim":
        return "arm_sim"
    if len(parts) >= 2 and (ROOT / parts[0] / parts[1]).is_dir():
        return parts[1]
    return "core"


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (a package's ``__init__`` not counted as its modules)."""
    mods = modules()
    known = set(mods)
    return {m: imports(p, known) - {m} for m, p in mods.items()}


def test_every_room_is_listed() -> None:
    rooms = {room(m) for m in modules()}
    assert rooms <= set(ROOMS), f"rooms missing from ROOMS and docs/architecture.md: {sorted(rooms - set(ROOMS))}"
    for name in ROOMS[2:]:
        doc = ast.get_docstring(ast.parse((ROOT / "arm_controller" / name / "__init__.py").read_text()))
        assert doc, f"arm_controller/{name}/__init__.py has no docstring saying what the room holds"


def test_rooms_import_only_rooms_below(graph: dict[str, set[str]]) -> None:
    upward = sorted(f"{m} -> {t}" for m, ts in graph.items() for t in ts
                    if ROOMS.index(room(t)) > ROOMS.index(room(m)))
    assert not upward, "imports against the room order:\n" + "\n".join(upward)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """The first import cycle a depth-first search meets, as ``[a, b, ..., a]``; None when there is none."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return [*stack[stack.index(t):], t]
            if t not in state and (cycle := visit(t)):
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m)):
            return cycle
    return None


def test_no_import_cycles(graph: dict[str, set[str]]) -> None:
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_cycle_check_can_fail(tmp_path: Path) -> None:
    # A cycle hidden in function bodies is found; a chain is not a cycle.
    (tmp_path / "a.py").write_text("def f():\n    from pkg import b\n")
    (tmp_path / "b.py").write_text("import pkg.c\n")
    (tmp_path / "c.py").write_text("def g():\n    from pkg.a import f\n")
    known = {"pkg.a", "pkg.b", "pkg.c"}
    fake = {f"pkg.{n}": imports(tmp_path / f"{n}.py", known) for n in "abc"}
    assert find_cycle(fake) == ["pkg.a", "pkg.b", "pkg.c", "pkg.a"]
    fake["pkg.c"] = set()
    assert find_cycle(fake) is None


def ros_imports(path: Path) -> list[str]:
    """The ROS packages (ROS_MODULES) the module at ``path`` imports anywhere in its body."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
        found += [n for n in names if n.split(".")[0] in ROS_MODULES]
    return found


def test_ros_only_in_the_adapters() -> None:
    offenders = [f"{m} imports {n}" for m, path in modules().items() if not m.startswith(ROS_ALLOWED)
                 for n in ros_imports(path)]
    assert not offenders, "\n".join(offenders)


def test_the_nodes_logic_is_ros_free(graph: dict[str, set[str]]) -> None:
    # What the nodes do beyond moving messages lives in modules that reach no ROS, even indirectly.
    mods = modules()
    ros = {m for m, path in mods.items() if ros_imports(path)}
    assert "arm_controller.nodes.controller_node" in ros and "arm_controller.nodes.plant.common" in ros
    for start in NODES_ROS_FREE:
        assert start in mods, start
        seen, todo = {start}, [start]
        while todo:
            for t in graph[todo.pop()] - seen:
                seen.add(t)
                todo.append(t)
        assert not seen & ros, f"{start} reaches ROS through {sorted(seen & ros)}"


def test_cli_modules_hold_only_the_command_line() -> None:
    # The tools' work is done by library modules; a cli module parses arguments and calls them.
    for path in sorted((ROOT / "arm_controller" / "cli").glob("*.py")):
        tree = ast.parse(path.read_text())
        classes = [n.name for n in tree.body if isinstance(n, ast.ClassDef)]
        assert not classes, f"{path.name} defines classes {classes}: they belong in a library room"
        if path.stem not in ("__init__", "common"):
            names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
            assert "main" in names, f"{path.name} has no main()"
