"""The README and docs/ as a reader uses them: every command parses, every file named exists.

A command line in a code block that starts with one of the tools (``arm-experiment``,
``.venv/bin/arm-score``, ``python -m arm_controller.cli.X``, ``make run RUN_ARGS=...``)
is parsed with that tool's own argparse parser; a ``ros2 run arm_controller EXE`` line
names an executable the package installs; a path in backquotes or a relative link names
a file or folder of the repository. ``docs/cli.md`` lists exactly each tool's options.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import shlex
from collections.abc import Iterator
from pathlib import Path

import pytest

from arm_controller.cli import reference
from arm_controller.controllers.base import PAPER_TERMS

REPO = Path(__file__).resolve().parents[2]
PAGES = sorted([REPO / "README.md", *(REPO / "docs").glob("*.md"), *(REPO / "examples").glob("*/README.md")])
TOOLS = dict(reference.TOOLS)
MODULES = {module: tool for tool, module in reference.TOOLS}
ROOTS = ("arm_sim/", "arm_controller/", "docs/", "test/", "bench/", "config/", "examples/", "scripts/", "launch/",
         ".ci/")
PLACEHOLDER = re.compile(r"[<>*{}]|\.\.\.|NAME|<.*>")


def _code_lines(text: str) -> Iterator[str]:
    """Lines of fenced (```) and indented (4 spaces) code blocks."""
    fenced = False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced or line.startswith("    "):
            yield line.strip()


def _commands() -> Iterator[tuple[str, str, list[str]]]:
    """(page, line, words) of every tool command line in the pages."""
    for page in PAGES:
        for line in _code_lines(page.read_text()):
            try:
                words = shlex.split(line, comments=True)
            except ValueError:
                continue
            if words:
                yield page.relative_to(REPO).as_posix(), line, words


def _tool_call(words: list[str]) -> tuple[str, list[str]] | None:
    """(tool, arguments) when ``words`` run one of the tools."""
    head = Path(words[0]).name
    if head in TOOLS:
        return head, words[1:]
    if len(words) > 2 and words[1] == "-m" and words[2] in MODULES:
        return MODULES[words[2]], words[3:]
    if words[:2] == ["make", "run"]:
        given = [w.split("=", 1)[1] for w in words[2:] if w.startswith("RUN_ARGS=")]
        return "arm-experiment", shlex.split(given[0]) if given else []
    return None


COMMANDS = [(page, line, call) for page, line, words in _commands() if (call := _tool_call(words))]


def test_the_readme_is_a_front_door() -> None:
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines (at most 200: reference goes in docs/)"


def test_the_pages_hold_tool_commands() -> None:
    assert {tool for _, _, (tool, _) in COMMANDS} == set(TOOLS)


@pytest.mark.parametrize(("page", "line", "call"), COMMANDS, ids=[f"{p}:{c[0]}" for p, _, c in COMMANDS])
def test_every_command_line_parses(page: str, line: str, call: tuple[str, list[str]]) -> None:
    tool, args = call
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        try:
            reference.parser_of(tool).parse_args(args)
        except SystemExit:
            pytest.fail(f"{page}: `{line}` does not parse: {errors.getvalue().strip()}")


def test_every_ros2_run_line_names_an_installed_executable() -> None:
    setup = (REPO / "setup.py").read_text()
    executables = set(re.findall(r'"([\w-]+) = arm_controller\.', setup))
    named = [(page, words[3]) for page, _, words in _commands()
             if words[:3] == ["ros2", "run", "arm_controller"] and len(words) > 3]
    assert named
    missing = [f"{page}: ros2 run arm_controller {exe}" for page, exe in named if exe not in executables]
    assert not missing, missing


def _named_paths(page: Path) -> Iterator[tuple[str, Path]]:
    text = page.read_text()
    for quoted in re.findall(r"`([^`\s]+)`", text):
        token = quoted.split("::")[0].rstrip(".,:;")
        if token.startswith(ROOTS) and not PLACEHOLDER.search(token):
            yield token, REPO / token
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if "://" in target or target.startswith("#"):
            continue
        path = target.split("#")[0]
        yield target, page.parent / path


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(REPO).as_posix() for p in PAGES])
def test_every_file_a_page_names_exists(page: Path) -> None:
    missing = sorted({token for token, path in _named_paths(page) if not path.exists()})
    assert not missing, f"{page.relative_to(REPO)} names what the repository does not have: {missing}"


def test_cli_page_lists_exactly_each_tools_options() -> None:
    page = (REPO / "docs" / "cli.md").read_text()
    sections = dict(re.findall(r"^### `([\w-]+)`\n(.*?)(?=^### |\Z)", page, flags=re.M | re.S))
    assert set(sections) == set(TOOLS)
    for tool, section in sections.items():
        parser = reference.parser_of(tool)
        wanted = {s for action in parser._actions for s in action.option_strings if s not in ("-h", "--help")}
        listed = {s for row in re.findall(r"^\| `([^`]*)`", section, flags=re.M)
                  for s in re.findall(r"(--?[\w-]+)", row.split(" ")[0])}
        assert listed == wanted, (f"docs/cli.md, {tool}: missing {sorted(wanted - listed)}, not an option "
                                  f"{sorted(listed - wanted)}; run python -m arm_controller.cli.reference --write")


def test_a_path_within_arm_controller_names_a_file_too() -> None:
    """``engines/batch.py`` in a page stands for ``arm_controller/engines/batch.py``."""
    rooms = tuple(f"{p.name}/" for p in (REPO / "arm_controller").iterdir() if (p / "__init__.py").is_file())
    missing = sorted({f"{page.relative_to(REPO)}: {token}" for page in PAGES
                      for token in re.findall(r"`([^`\s]+\.py)`", page.read_text())
                      if token.startswith(rooms) and not PLACEHOLDER.search(token)
                      and not (REPO / "arm_controller" / token).exists()})
    assert not missing, missing


def test_the_foxglove_layout_selects_the_laws_terms_by_name() -> None:
    """A plugin's terms are its own (``u_sta``): an index would plot them under a paper term's label."""
    layout = json.loads((REPO / "docs" / "foxglove" / "arm_controller.json").read_text())
    values = [(p["value"], p["label"]) for c in layout["configById"].values() for p in c.get("paths", ())]
    assert not [v for v, _ in values if ".terms[" in v and "{name==" not in v], "a term selected by index"
    by_name = [(re.fullmatch(r"/studio_script/controller_terms\.terms\[:\]\{name=='(\w+)'\}\.j([12])", v), label)
               for v, label in values if "{name==" in v]
    assert by_name and all(m is not None and label == f"{m[1]} j{m[2]}" and m[1] in PAPER_TERMS
                           for m, label in by_name)
    (script,) = layout["userNodes"].values()
    assert 'export const output = "/studio_script/controller_terms"' in script["sourceCode"]
    assert "term_names.map" in script["sourceCode"]
