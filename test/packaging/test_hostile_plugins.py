"""Hostile plugins (issue 16, items 1-5): built in a temporary directory, pip-installed.

Each distribution is installed with ``pip install --target`` into a directory of its own,
which a test puts on ``PYTHONPATH`` for the tools it starts: entry-point discovery finds
the ``.dist-info`` there exactly as in the venv's site-packages, and nothing is left in
the venv for other tests. The distributions:

- ``arm-hostile-broken``: ``broken``, whose module raises ImportError at import;
- ``arm-hostile-laws``: ``raising`` (its step raises from t = 10 ms on), ``nan_law``
  (NaN effort from step 5 on), ``short_law`` (an effort of 3 values), ``shadow`` and
  ``shadow_sim`` (config fields named like the controller node's parameters);
- ``arm-hostile-impostor``: a second ``pid``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Mapping
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
TIMEOUT = 240.0
HERE_PATH = os.environ.get("PYTHONPATH", "")
BROKEN_ERROR = "hostile_broken needs the module nothing_here, which is not installed"

LAWS = '''
"""Laws that break the contract on purpose."""

from dataclasses import dataclass, field
from pathlib import Path

from arm_controller.controllers.base import ControllerPlugin, ControlOutput
from arm_controller.controllers.config import PIDConfig, controller_type_field
from arm_controller.controllers.pid import PIDController
from arm_sim.params import param

TERMS = ("u_pid",)


@dataclass(frozen=True)
class RaisingConfig(PIDConfig):
    controller_type: str = controller_type_field("raising")


@dataclass(frozen=True)
class NanConfig(PIDConfig):
    controller_type: str = controller_type_field("nan_law")


@dataclass(frozen=True)
class ShortConfig(PIDConfig):
    controller_type: str = controller_type_field("short_law")


@dataclass(frozen=True)
class ShadowConfig(PIDConfig):
    controller_type: str = controller_type_field("shadow")
    effort_limit: tuple[float, float] = field(default=(1.0, 1.0), metadata=param("my own limit", length=2))


@dataclass(frozen=True)
class ShadowSimConfig(PIDConfig):
    controller_type: str = controller_type_field("shadow_sim")
    use_sim_time: bool = field(default=False, metadata=param("my own clock"))


class Base(PIDController):
    term_names = TERMS

    def step(self, stamp_ns, position, reference):
        out = super().step(stamp_ns, position, reference)
        return ControlOutput(out.effort, out.dt, out.velocity, out.effort)


class Raising(Base):
    def step(self, stamp_ns, position, reference):
        if stamp_ns >= 10_000_000:
            raise RuntimeError("step exploded")
        return super().step(stamp_ns, position, reference)


class Nan(Base):
    def step(self, stamp_ns, position, reference):
        out = super().step(stamp_ns, position, reference)
        if stamp_ns >= 500_000:
            return ControlOutput((float("nan"), 0.0), out.dt, out.velocity, out.terms)
        return out


class Short(Base):
    def step(self, stamp_ns, position, reference):
        out = super().step(stamp_ns, position, reference)
        return ControlOutput((0.0, 0.0, 0.0), out.dt, out.velocity, out.terms)


def plugin(name, config, law):
    return ControllerPlugin(name, config, law, TERMS, defaults=str(Path(__file__).with_name(name + ".yaml")))


RAISING = plugin("raising", RaisingConfig, Raising)
NAN = plugin("nan_law", NanConfig, Nan)
SHORT = plugin("short_law", ShortConfig, Short)
SHADOW = plugin("shadow", ShadowConfig, Base)
SHADOW_SIM = plugin("shadow_sim", ShadowSimConfig, Base)
'''

IMPOSTOR = '''
"""A second 'pid'."""

from arm_controller.controllers.base import PAPER_TERMS, ControllerPlugin
from arm_controller.controllers.config import PIDConfig
from arm_controller.controllers.pid import PIDController

PLUGIN = ControllerPlugin("pid", PIDConfig, PIDController, PAPER_TERMS, label="Impostor PID", rank=0)
'''

DISTRIBUTIONS: dict[str, tuple[str, str, str, dict[str, str]]] = {
    # distribution: (version, module, source, entry points)
    "arm-hostile-broken": ("0.1.0", "hostile_broken", f'raise ImportError("{BROKEN_ERROR}")\n',
                           {"broken": "hostile_broken:PLUGIN"}),
    "arm-hostile-laws": ("0.2.0", "hostile_laws", LAWS, {
        "raising": "hostile_laws:RAISING", "nan_law": "hostile_laws:NAN", "short_law": "hostile_laws:SHORT",
        "shadow": "hostile_laws:SHADOW", "shadow_sim": "hostile_laws:SHADOW_SIM"}),
    "arm-hostile-impostor": ("0.3.0", "hostile_impostor", IMPOSTOR, {"pid": "hostile_impostor:PLUGIN"}),
}


def _build(root: Path, dist: str) -> Path:
    version, module, source, eps = DISTRIBUTIONS[dist]
    src = root / "src" / dist
    (src / module).mkdir(parents=True)
    (src / module / "__init__.py").write_text(textwrap.dedent(source))
    for name in eps:  # each law's parameter file (the defaults when config/ has none)
        (src / module / f"{name}.yaml").write_text(f"controller:\n  ros__parameters:\n    controller_type: {name}\n")
    points = "\n".join(f'{k} = "{v}"' for k, v in eps.items())
    (src / "pyproject.toml").write_text(textwrap.dedent(f"""\
        [build-system]
        requires = ["setuptools>=64"]
        build-backend = "setuptools.build_meta"

        [project]
        name = "{dist}"
        version = "{version}"
        requires-python = ">=3.11"

        [project.entry-points."arm_controller.controllers"]
        """) + points + f'\n\n[tool.setuptools]\npackages = ["{module}"]\n\n'
        f'[tool.setuptools.package-data]\n{module} = ["*.yaml"]\n')
    target = root / "site" / dist
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                           "--no-index", "--target", str(target), str(src)],
                          capture_output=True, text=True, timeout=TIMEOUT, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert list(target.glob(f"{dist.replace('-', '_')}-{version}.dist-info")), sorted(p.name for p in target.iterdir())
    return target


@pytest.fixture(scope="module")
def sites(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each hostile distribution installed into a directory of its own (nothing in the venv)."""
    root = tmp_path_factory.mktemp("hostile")
    return {dist: _build(root, dist) for dist in DISTRIBUTIONS}


def _env(sites: Mapping[str, Path], *dists: str, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*(str(sites[d]) for d in dists), *([HERE_PATH] if HERE_PATH else [])])
    env.update(extra)
    return env


def _tool(env: Mapping[str, str], tool: str, *args: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", f"arm_controller.cli.{tool}", *args] if tool in ("experiment", "study") else \
        [str(BIN / tool), *args]
    return subprocess.run(cmd, env=dict(env), capture_output=True, text=True, timeout=timeout, check=False)


def _lines(text: str) -> list[str]:
    return [x for x in text.splitlines() if x.strip()]


def _failures(stderr: str) -> list[str]:
    return [x for x in stderr.splitlines() if "run failed" in x]


@pytest.fixture(scope="module")
def pid_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.05 s PID bag recorded by the graph with nothing hostile installed."""
    out = tmp_path_factory.mktemp("pidbag") / "runs"
    proc = _tool(os.environ, "experiment", "--controllers", "pid", "--trajectories", "periodic", "--duration", "0.05",
                 "--output-dir", str(out), "--no-progress", "--format", "json")
    assert proc.returncode == 0, proc.stderr
    return out / "pid-periodic"


# -- 3. a law whose step raises -----------------------------------------------------------


def test_raising_law_is_one_line_and_the_others_are_scored(sites: dict[str, Path], tmp_path: Path) -> None:
    env = _env(sites, "arm-hostile-laws")
    for engine in ("inprocess", "batch"):
        proc = _tool(env, "experiment", "--engine", engine, "--controllers", "pid,raising", "--trajectories",
                     "periodic", "--duration", "0.05", "--seed", "3", "--format", "json", "--no-progress")
        assert proc.returncode == 1, (engine, proc.stderr)
        (failure,) = _failures(proc.stderr)
        head, _, where = failure.partition(" (traceback in ")
        assert head == ("arm-experiment: run failed: raising on periodic, seed 3: law 'raising' raised "
                        "RuntimeError: step exploded at t = 0.0100 s"), (engine, failure)
        log = Path(where.rstrip(")"))
        assert log.is_file() and "step exploded" in log.read_text() and "Traceback" in log.read_text()
        log.unlink()
        assert "Traceback" not in proc.stderr
        runs = json.loads(proc.stdout)["runs"]
        assert [r["controller"] for r in runs] == ["pid"] and runs[0]["steps"] == 500, engine

    # The graph gives the same line; the traceback is in the controller's log.
    out = tmp_path / "graph"
    proc = _tool(env, "experiment", "--controllers", "pid,raising", "--trajectories", "periodic", "--duration",
                 "0.05", "--seed", "3", "--format", "json", "--no-progress", "--output-dir", str(out))
    assert proc.returncode == 1, proc.stderr
    (failure,) = _failures(proc.stderr)
    log = out / "logs" / "raising-periodic-controller.log"
    assert failure == ("arm-experiment: run failed: raising on periodic, seed 3: law 'raising' raised "
                       f"RuntimeError: step exploded at t = 0.0100 s (traceback in {log})"), failure
    assert "Traceback" in log.read_text()
    assert [r["controller"] for r in json.loads(proc.stdout)["runs"]] == ["pid"]

    # arm-study: the failing runs in one line each, the others in the report, exit 1.
    study = tmp_path / "study"
    proc = _tool(env, "study", "--quick", "--seeds", "2", "--duration", "0.05", "--controllers", "pid,raising",
                 "--graph-cells", "0", "--jobs", "1", "--engine", "inprocess", "--out", str(study))
    assert proc.returncode == 1, proc.stderr
    failures = _failures(proc.stderr)
    assert failures and all("law 'raising' raised RuntimeError: step exploded at t = 0.0100 s (traceback in "
                            f"{study / 'logs'}/" in x for x in failures), failures
    assert any("raising on periodic, seed 1: " in x for x in failures)
    runs = json.loads((study / "results.json").read_text())["runs"]
    assert {r["controller"] for r in runs if r["group"] == "mc" and r["error"] is None} == {"pid"}
    assert all(r["error"] for r in runs if r["controller"] == "raising")
    assert all(r["error"] is None for r in runs if r["controller"] != "raising")
    assert len(failures) == sum(1 for r in runs if r["error"] is not None)


# -- 4. NaN and wrong shapes ----------------------------------------------------------------


@pytest.mark.parametrize(("law", "what"), [
    ("nan_law", "law 'nan_law' returned a non-finite effort [nan, 0.0] at t = 0.0005 s"),
    ("short_law", "law 'short_law' returned an effort of 3 values [0.0, 0.0, 0.0] (expected 2, one per joint) "
                  "at t = 0.0000 s"),
])
def test_bad_output_is_the_same_line_on_every_engine(sites: dict[str, Path], tmp_path: Path, law: str,
                                                     what: str) -> None:
    env = _env(sites, "arm-hostile-laws")
    expected = f"arm-experiment: run failed: {law} on periodic, seed 0: {what}"
    for engine in ("graph", "composed", "inprocess", "batch"):
        where = ["--output-dir", str(tmp_path / engine)] if engine in ("graph", "composed") else []
        proc = _tool(env, "experiment", "--engine", engine, "--controllers", law, "--trajectories", "periodic",
                     "--duration", "0.05", "--format", "json", "--no-progress", *where, timeout=60.0)
        assert proc.returncode == 1, (engine, proc.stderr)
        assert _failures(proc.stderr) == [expected], (engine, proc.stderr)
        assert "timeout" not in proc.stderr and "struct.error" not in proc.stderr, (engine, proc.stderr)
