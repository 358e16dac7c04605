"""The README and docs/*.md name only files that exist.

Every path rooted at a top-level entry of the repository (``test/...py``,
``arm_controller/...``, ``docs/...``, ``config/...``, ...) or at a subpackage of
``arm_controller`` (``engines/batch.py`` stands for ``arm_controller/engines/batch.py``)
must exist; a glob (``test/integration/test_integrity_*.py``) must match at least one
file. Placeholders (``config/<type>.yaml``, ``{plant,controller}``) are not paths. A
name without a suffix (``arm_msgs/ControllerState``, a message type) is a path only
when written with a trailing slash (``docs/foxglove/``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from arm_controller.controllers.base import PAPER_TERMS

ROOT = Path(__file__).resolve().parents[2]
TOP = ("arm_controller", "arm_sim", "test", "docs", "config", "bench", "examples", "launch", "arm_msgs", "scripts",
       "resource")
SUBPACKAGES = tuple(p.name for p in (ROOT / "arm_controller").iterdir() if (p / "__init__.py").is_file())
# Not preceded by a path character (``src/arm_controller/...``, ``~/.cache/arm_controller``, ``$base/lib/...``).
_PATH = re.compile(r"(?<![\w/.<>~$-])((?:" + "|".join((*TOP, *SUBPACKAGES)) + r")/[\w./*\-]*)")
TOP_FILES = ("setup.py", "setup.cfg", "package.xml", "Makefile", "requirements.txt", "rosdep.yaml", "conftest.py")


def named_paths(text: str) -> list[str]:
    """The repository paths ``text`` names (placeholders and type names left out)."""
    out = []
    for m in _PATH.finditer(text):
        path = m.group(1).rstrip(".,;:")
        if text[m.end(1):m.end(1) + 1] in ("<", "{"):
            continue  # a placeholder follows: config/<type>.yaml
        if not path.endswith("/") and "." not in path.rsplit("/", 1)[-1]:
            continue  # no suffix and no trailing slash: a type's name, not a file's
        out.append(path)
    return out


def missing(paths: list[str], root: Path = ROOT) -> list[str]:
    """Those of ``paths`` that name nothing under ``root`` (a subpackage's path under arm_controller/)."""
    gone = []
    for path in paths:
        base = root if path.split("/", 1)[0] in TOP or path in TOP_FILES else root / "arm_controller"
        found = any(base.glob(path)) if "*" in path else (base / path).exists()
        if not found:
            gone.append(path)
    return gone


def documents() -> list[Path]:
    """README.md and every page of docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_the_check_finds_a_missing_file_and_skips_placeholders(tmp_path: Path) -> None:
    (tmp_path / "test" / "unit").mkdir(parents=True)
    (tmp_path / "test" / "unit" / "test_a.py").write_text("")
    text = ("see `test/unit/test_a.py`, `test/test_gone.py`, `test/unit/test_*.py`, `config/<type>.yaml`, "
            "`arm_msgs/ControllerState`, and test/unit/.")
    assert named_paths(text) == ["test/unit/test_a.py", "test/test_gone.py", "test/unit/test_*.py", "test/unit/"]
    assert missing(named_paths(text), tmp_path) == ["test/test_gone.py"]
    assert missing(["engines/no_such_module.py", "engines/batch.py"]) == ["engines/no_such_module.py"]


def test_every_file_the_readme_and_docs_name_exists() -> None:
    gone = {}
    for doc in documents():
        text = doc.read_text()
        paths = named_paths(text) + [f for f in TOP_FILES if f"`{f}`" in text]
        if lost := missing(paths):
            gone[doc.relative_to(ROOT).as_posix()] = lost
    assert not gone, f"paths named in the docs that do not exist: {gone}"


def test_the_docs_name_the_test_files_they_cite() -> None:
    """At least the test files: a renamed test leaves a stale reference behind (issue 20)."""
    cited = [p for doc in documents() for p in named_paths(doc.read_text()) if p.startswith("test/")]
    assert len(cited) >= 5 and not missing(cited)


def test_the_foxglove_layout_selects_the_laws_terms_by_name() -> None:
    """A plugin's terms are its own (``u_sta``): an index would plot them under a paper term's label."""
    layout = json.loads((ROOT / "docs" / "foxglove" / "arm_controller.json").read_text())
    values = [(p["value"], p["label"]) for c in layout["configById"].values() for p in c["paths"]]
    assert not [v for v, _ in values if ".terms[" in v and "{name==" not in v], "a term selected by index"
    by_name = [(re.fullmatch(r"/studio_script/controller_terms\.terms\[:\]\{name=='(\w+)'\}\.j([12])", v), label)
               for v, label in values if "{name==" in v]
    assert by_name and all(m is not None and label == f"{m[1]} j{m[2]}" and m[1] in PAPER_TERMS
                           for m, label in by_name)
    (script,) = layout["userNodes"].values()
    assert 'export const output = "/studio_script/controller_terms"' in script["sourceCode"]
    assert "term_names.map" in script["sourceCode"]
