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

from arm_controller.bags.runstatus import read_status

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
    # Its bag says the law failed (the controller's status on /diagnostics), not "interrupted".
    status = read_status(out / "raising-periodic")
    assert status is not None and status.status == "failed" and "step exploded" in status.detail, status
    assert abs(status.time_s - 0.01) < 1e-9, status
    composed = tmp_path / "composed"
    proc = _tool(env, "experiment", "--engine", "composed", "--controllers", "raising", "--trajectories", "periodic",
                 "--duration", "0.05", "--no-progress", "--output-dir", str(composed))
    assert proc.returncode == 1, proc.stderr
    status = read_status(composed / "raising-periodic")
    assert status is not None and status.status == "failed" and "step exploded" in status.detail, status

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


# -- 1. a broken plugin ---------------------------------------------------------------------


BROKEN = f"broken (broken: arm-hostile-broken 0.1.0: ImportError: {BROKEN_ERROR})"


def test_broken_plugin_is_noticed_only_where_it_is_used(sites: dict[str, Path], pid_bag: Path,
                                                        tmp_path: Path) -> None:
    env = _env(sites, "arm-hostile-broken")
    # Tools that do not use it: a PID run, and arm-score / arm-plot / arm-replay of a PID bag.
    proc = _tool(env, "experiment", "--engine", "inprocess", "--controllers", "pid", "--trajectories", "periodic",
                 "--duration", "0.05", "--format", "json", "--no-progress")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    proc = _tool(env, "arm-score", str(pid_bag), "--format", "json")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert [r["controller"] for r in json.loads(proc.stdout)["runs"]] == ["pid"]
    proc = _tool(env, "arm-plot", str(pid_bag), "--out", str(tmp_path / "figures"))
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert any((tmp_path / "figures").glob("*.png"))
    proc = _tool(env, "arm-replay", str(pid_bag), "--controller", "pid", "--output", str(tmp_path / "replayed"))
    assert proc.returncode == 0 and "identical (bitwise): yes" in proc.stdout, proc.stdout + proc.stderr

    # Listings show it and go on.
    for tool in ("experiment", "study", "arm-replay"):
        text = "".join(_tool(env, tool, "--help").stdout.split())  # argparse wraps at spaces and hyphens
        assert "".join(BROKEN.split()) in text and "pid,nftsmc,nftsmc_tde,nftsmc_arbnn" in text, (tool, text)
    # The default --controllers skips it with that note.
    proc = _tool(env, "experiment", "--engine", "inprocess", "--trajectories", "periodic", "--duration", "0.05",
                 "--format", "json", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert _lines(proc.stderr) == [f"arm-experiment: skipping law {BROKEN}"]
    assert [r["controller"] for r in json.loads(proc.stdout)["runs"]] == ["pid", "nftsmc", "nftsmc_tde",
                                                                          "nftsmc_arbnn"]

    # Using it: one line, exit 2, naming the distribution and the error.
    expected = (f"parameter '--controllers': law 'broken' is broken: arm-hostile-broken 0.1.0: ImportError: "
                f"{BROKEN_ERROR}")
    for tool in ("experiment", "study"):
        proc = _tool(env, tool, "--controllers", "pid,broken", "--out" if tool == "study" else "--duration",
                     str(tmp_path / "study") if tool == "study" else "0.05")
        prog = f"arm-{tool}"
        assert proc.returncode == 2 and _lines(proc.stderr) == [f"{prog}: {expected}"], (tool, proc.stderr)
    proc = _tool(env, "arm-replay", str(pid_bag), "--controller", "broken")
    assert proc.returncode == 2 and _lines(proc.stderr) == [
        f"arm-replay: parameter '--controller': law 'broken' is broken: arm-hostile-broken 0.1.0: ImportError: "
        f"{BROKEN_ERROR}"], proc.stderr


# -- 2. two distributions, one name -----------------------------------------------------------------


def test_a_second_pid_is_refused_unless_chosen_and_bags_keep_their_law(sites: dict[str, Path], pid_bag: Path,
                                                                       tmp_path: Path) -> None:
    env = _env(sites, "arm-hostile-impostor")
    ambiguous = ("parameter '{key}': law 'pid' (a built-in name) is registered by 2 distributions: "
                 "{first} and {second}; choose one with ARM_CONTROLLER_OVERRIDE=pid=<distribution>")
    impostor = "arm-hostile-impostor 0.3.0 (hostile_impostor:PLUGIN)"
    builtin = "arm-controller 0.1.0 (arm_controller.controllers.pid:PLUGIN)"
    line = ambiguous.format(key="{key}", first=builtin, second=impostor)  # this package's first
    for tool, args, key in (("experiment", ("--controllers", "pid", "--duration", "0.05"), "--controllers"),
                            ("study", ("--controllers", "pid,nftsmc", "--out", str(tmp_path / "s")), "--controllers"),
                            ("arm-replay", (str(pid_bag), "--controller", "pid"), "--controller"),
                            ("arm-tune", ("--controller", "pid", "--out", str(tmp_path / "t")), "--controller")):
        proc = _tool(env, tool, *args)
        prog = tool if tool.startswith("arm-") else f"arm-{tool}"
        assert proc.returncode == 2, (tool, proc.stderr)
        assert _lines(proc.stderr) == [f"{prog}: {line.format(key=key)}"], (tool, proc.stderr)

    # An old PID bag keeps the label its bag recorded, whatever is installed now.
    proc = _tool(env, "arm-score", str(pid_bag))
    assert proc.returncode == 0, proc.stderr
    assert any(x.startswith("PID ") for x in proc.stdout.splitlines()) and "Impostor" not in proc.stdout
    scored = json.loads(_tool(env, "arm-score", str(pid_bag), "--format", "json").stdout)
    assert scored["runs"][0]["law"] == "arm-controller 0.1.0"

    # Chosen explicitly, the impostor runs; its bag records it, and keeps it when it is gone.
    chosen = _env(sites, "arm-hostile-impostor", ARM_CONTROLLER_OVERRIDE="pid=arm-hostile-impostor")
    out = tmp_path / "runs"
    proc = _tool(chosen, "experiment", "--controllers", "pid", "--trajectories", "periodic", "--duration", "0.05",
                 "--output-dir", str(out), "--no-progress")
    assert proc.returncode == 0 and "Impostor PID" in proc.stdout, proc.stdout + proc.stderr
    for where in (chosen, env, _env(sites)):  # chosen, ambiguous, not installed
        proc = _tool(where, "arm-score", str(out / "pid-periodic"), "--format", "json")
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout)["runs"][0]["law"] == "arm-hostile-impostor 0.3.0"
        table = _tool(where, "arm-score", str(out / "pid-periodic")).stdout
        assert any(x.startswith("Impostor PID ") for x in table.splitlines()), table
    # A choice that names a distribution that does not register the name: one line, exit 2.
    wrong = _env(sites, "arm-hostile-impostor", ARM_CONTROLLER_OVERRIDE="pid=arm-nobody")
    proc = _tool(wrong, "experiment", "--controllers", "pid", "--duration", "0.05")
    assert proc.returncode == 2 and _lines(proc.stderr) == [
        "arm-experiment: environment: parameter '--controllers': ARM_CONTROLLER_OVERRIDE chooses arm-nobody for "
        "law 'pid', but arm-nobody does not register it (registered by arm-controller 0.1.0, "
        "arm-hostile-impostor 0.3.0)"], proc.stderr


# -- 5. config fields named like node parameters ------------------------------------------------------------


@pytest.mark.parametrize(("law", "field", "owner"), [
    ("shadow", "effort_limit", "the controller node's parameter 'effort_limit'"),
    ("shadow_sim", "use_sim_time", "the parameter 'use_sim_time' rclpy declares on every node"),
])
def test_config_field_shadowing_a_node_parameter_is_refused(sites: dict[str, Path], law: str, field: str,
                                                            owner: str) -> None:
    env = _env(sites, "arm-hostile-laws")
    cls = "ShadowConfig" if law == "shadow" else "ShadowSimConfig"
    why = (f"law {law!r} is broken: arm-hostile-laws 0.2.0: config field {field!r} of {cls} collides with "
           f"{owner}; rename the field")
    for engine in ("inprocess", "graph"):
        proc = _tool(env, "experiment", "--engine", engine, "--controllers", law, "--duration", "0.05")
        assert proc.returncode == 2, proc.stderr
        assert _lines(proc.stderr) == [f"arm-experiment: parameter '--controllers': {why}"], proc.stderr
    # The node itself refuses it as well, before it runs.
    proc = subprocess.run([sys.executable, "-m", "arm_controller.nodes.controller_node", "--ros-args", "-p",
                           f"controller_type:={law}"], env=env, capture_output=True, text=True, timeout=60,
                          check=False)
    expected = [f"controller_node.py: parameter 'controller_type': {why}"]
    assert proc.returncode == 2 and _lines(proc.stderr) == expected, proc.stderr
