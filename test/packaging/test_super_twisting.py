"""A second out-of-tree law, written from docs/plugins.md alone: examples/super_twisting.

The super-twisting sliding-mode controller is pip-installed (a copy, no network, no build
isolation) for this module and uninstalled afterwards whatever happens. Its compiled step
runs on the batch engine bit for bit as in process, every engine gives the same scores,
its terms are the law the page and its docstring write, and its copy of the template test
passes.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from example_plugins import BIN, TIMEOUT, installed_example, run

from arm_controller.bags.read import read_run
from arm_controller.controllers import registry
from arm_controller.engines.batch import Job, run_batch, unsupported
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_sim import params
from arm_sim.params import ConfigError

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "super_twisting"
DIST = "arm-super-twisting"
LAW = "super_twisting"
TERMS = ("sliding_surface", "u_eq", "u_sta")


def _run(*cmd: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess[str]:
    return run(*cmd, timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The example installed from a copy (the source tree stays clean); always uninstalled."""
    with installed_example("super_twisting", DIST, tmp_path_factory.mktemp("plugin")) as src:
        yield src


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x).view(np.int64)


def test_found_by_name_with_its_parameters_and_kernel(installed: Path) -> None:
    assert LAW in registry.controller_types()
    plugin = registry.get(LAW)
    assert plugin.term_names == TERMS and registry.label(LAW) == "Super-twist."
    assert registry.parameter_file(config_dir(), LAW).name == "super_twisting.yaml"
    config = load_controller(config_dir(), LAW, {})
    assert config.controller_type == LAW and config.initial_velocity == "reference"
    assert (config.lam, config.k1, config.k2) == ((20.0, 20.0), (30.0, 30.0), (500.0, 500.0))  # type: ignore[attr-defined]
    assert unsupported(config) is None  # its step compiles into the batch loop
    with pytest.raises(ConfigError, match="lam"):
        params.parse(plugin.config_class, {"lam": [0.0, 1.0]}, "test")  # lambda > 0: the surface needs a slope


def test_the_terms_are_the_super_twisting_law(installed: Path) -> None:
    """s = e' + lambda e; u_sta = M0 w with w = -k1 |s|^(1/2) sign(s) + z, z' = -k2 sign(s); u_eq + u_sta = U."""
    plant = load_plant(config_dir(), {"duration": 0.2, "seed": 0})
    config = load_controller(config_dir(), LAW, {"trajectory": "aperiodic"})
    run = run_inprocess(plant, config)
    lam, k1, k2 = (np.array(getattr(config, f)) for f in ("lam", "k1", "k2"))
    e, e_dot = run["position"] - run["reference_position"], run["velocity"] - run["reference_velocity"]
    s = e_dot + lam * e
    np.testing.assert_allclose(run["sliding_surface"], s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run["u_eq"] + run["u_sta"], run["effort"], rtol=0, atol=1e-9)
    # z_k = -k2 sum_i sign(s_i) dt_i (dt_0 = 0): w = M0^-1 u_sta at each sample is -k1 sqrt|s| sign s + z.
    dt = np.diff(run.time, prepend=run.time[0])[:, None]
    z = -np.cumsum(k2 * np.sign(s) * dt, axis=0)
    w = -k1 * np.sqrt(np.abs(s)) * np.sign(s) + z
    model = config.scaled(1.0)  # type: ignore[attr-defined]
    for k in range(0, run.steps, 97):
        m11, m12, m22, _, _ = model.terms(*run["position"][k], *run["velocity"][k])
        expected = (m11 * w[k, 0] + m12 * w[k, 1], m12 * w[k, 0] + m22 * w[k, 1])
        np.testing.assert_allclose(run["u_sta"][k], expected, rtol=1e-9, atol=1e-9)
    assert np.abs(run["position"] - run["reference_position"]).max() < 1e-3  # it tracks


def test_the_batch_engine_runs_its_step_bitwise_as_in_process(installed: Path) -> None:
    plant = load_plant(config_dir(), {"duration": 0.1, "seed": 3})
    for trajectory in ("periodic", "aperiodic", "pick_and_place"):
        control = load_controller(config_dir(), LAW, {"trajectory": trajectory})
        (outcome,) = run_batch([Job(plant, control)], record=True)
        local = run_inprocess(plant, control)
        assert outcome.result is not None and set(outcome.result.signals) == set(local.signals)
        for name, values in local.signals.items():
            assert np.array_equal(_bits(outcome.result[name]), _bits(values)), (trajectory, name)


def _experiment(engine: str, out: Path | None) -> dict[str, object]:
    where = ["--output-dir", str(out)] if out is not None else []
    proc = _run(sys.executable, "-m", "arm_controller.cli.experiment", "--engine", engine, "--controllers", LAW,
                "--trajectories", "periodic", "--duration", "0.1", *where, "--format", "json", "--no-progress")
    if engine == "batch":
        assert proc.stderr.strip() == ""  # no fallback line: its own step is compiled into the loop
    (run,) = json.loads(proc.stdout)["runs"]
    assert run["controller"] == LAW and run["engine"] == engine
    return dict(run)


def test_every_engine_agrees_and_every_tool_takes_its_bag(installed: Path, tmp_path: Path) -> None:
    out = tmp_path / "runs"
    runs = {engine: _experiment(engine, where) for engine, where in (
        ("graph", out), ("composed", tmp_path / "composed"), ("inprocess", None), ("batch", None))}
    assert runs["graph"]["rmse"] == runs["composed"]["rmse"] == runs["inprocess"]["rmse"] == runs["batch"]["rmse"]
    bag = out / f"{LAW}-periodic"
    graph = read_run(bag)
    plant = load_plant(config_dir(), {"duration": 0.1, "seed": 0})
    local = run_inprocess(plant, load_controller(config_dir(), LAW, {"trajectory": "periodic"}))
    for name in ("position", "effort", *TERMS):
        assert np.array_equal(_bits(graph[name]), _bits(local[name])), name
    scored = json.loads(_run(str(BIN / "arm-score"), str(bag), "--format", "json").stdout)
    assert "arm-super-twisting 0.1.0" in json.dumps(scored)
    replay = _run(str(BIN / "arm-replay"), str(bag), "--controller", LAW).stdout
    assert "identical (bitwise): yes" in replay, replay
    figures = tmp_path / "figures"
    _run(str(BIN / "arm-plot"), str(bag), "--out", str(figures))
    assert any(figures.glob("*.png"))


def test_the_template_test_copied_into_the_example_passes(installed: Path) -> None:
    proc = _run(sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(EXAMPLE / "tests"))
    assert " passed" in proc.stdout and "failed" not in proc.stdout, proc.stdout


def test_arm_tune_searches_its_declared_fields(installed: Path, tmp_path: Path) -> None:
    out = tmp_path / "design"
    _run(str(BIN / "arm-tune"), "--controller", LAW, "--trials", "4", "--duration", "0.2", "--workers", "1",
         "--out", str(out), "--no-progress")
    best = json.loads((out / "best.json").read_text())
    assert set(best["best"]["overrides"]) == {"lam", "k1", "k2"}, best
    assert best["trials"]["complete"] >= 4 and (out / "params" / f"{LAW}.yaml").is_file()
