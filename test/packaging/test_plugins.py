"""An out-of-tree control law as a plugin: examples/computed_torque, installed into the venv.

The example is pip-installed (a copy, no network, no build isolation) for this module
and uninstalled afterwards whatever happens. It then runs like the paper's laws:
graph -> bag -> arm-score -> arm-replay (bitwise identity) -> arm-plot -> a short arm-study.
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
from arm_controller.engines.batch import Job, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_sim import params
from arm_sim.params import ConfigError

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "computed_torque"
DIST = "arm-computed-torque"
LAW = "computed_torque"


def _run(*cmd: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess[str]:
    return run(*cmd, timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The example plugin installed from a copy (the source tree stays clean); always uninstalled."""
    with installed_example("computed_torque", DIST, tmp_path_factory.mktemp("plugin")) as src:
        yield src


def test_plugin_is_found_by_name_with_its_parameters(installed: Path) -> None:
    names = registry.controller_types()
    assert names[:4] == ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn") and LAW in names
    plugin = registry.get(LAW)
    assert plugin.term_names == ("u_model", "u_feedback")
    assert registry.label(LAW) == "Comp. torque"
    path = registry.parameter_file(config_dir(), LAW)  # not in config/: the plugin's own file
    assert path.name == "computed_torque.yaml" and path.is_file()
    config = load_controller(config_dir(), LAW, {})
    assert config.controller_type == LAW and config.kp == (2500.0, 2500.0)  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="kd"):
        params.parse(plugin.config_class, {"kd": [-1.0, 0.0]}, "test")


def _experiment(engine: str, out: Path | None) -> dict[str, object]:
    """``arm-experiment`` with the plugin alone, 0.1 s of the periodic trajectory: its JSON run."""
    where = ["--output-dir", str(out)] if out is not None else []
    text = _run(sys.executable, "-m", "arm_controller.cli.experiment", "--engine", engine, "--controllers", LAW,
                "--trajectories", "periodic", "--duration", "0.1", *where, "--format", "json",
                "--no-progress").stdout
    (run,) = json.loads(text)["runs"]
    assert run["controller"] == LAW
    return dict(run)


def test_plugin_through_graph_score_replay_plot_and_study(installed: Path, tmp_path: Path) -> None:
    out = tmp_path / "runs"
    # Every engine takes the plugin by name, with the same scores.
    runs = {engine: _experiment(engine, where)
            for engine, where in (("graph", out), ("composed", tmp_path / "composed"), ("inprocess", None))}
    assert runs["graph"]["rmse"] == runs["composed"]["rmse"] == runs["inprocess"]["rmse"]
    bag = out / f"{LAW}-periodic"
    graph = read_run(bag)
    assert graph.controller == LAW and graph.steps == 1000

    # The graph recorded the plugin's own terms, bit for bit what the in-process engine computes.
    plant = load_plant(config_dir(), {"duration": 0.1, "seed": 0})
    local = run_inprocess(plant, load_controller(config_dir(), LAW, {"trajectory": "periodic"}))
    for name in ("position", "effort", "u_model", "u_feedback"):
        assert np.array_equal(graph[name].view(np.int64), local[name].view(np.int64)), name
    np.testing.assert_allclose(graph["u_model"] + graph["u_feedback"], graph["effort"], rtol=0, atol=1e-9)

    scored = json.loads(_run(str(BIN / "arm-score"), str(bag), "--format", "json").stdout)
    assert LAW in json.dumps(scored)

    replay = _run(str(BIN / "arm-replay"), str(bag), "--controller", LAW).stdout
    assert "identical (bitwise): yes" in replay, replay

    figures = tmp_path / "figures"
    _run(str(BIN / "arm-plot"), str(bag), "--out", str(figures))
    assert any(figures.glob("*.png"))

    study = tmp_path / "study"
    _run(str(BIN / "arm-study"), "--quick", "--seeds", "2", "--duration", "0.05", "--controllers", f"pid,{LAW}",
         "--graph-cells", "0", "--jobs", "1", "--out", str(study))
    report = (study / "results.md").read_text()
    assert "| Comp. torque |" in report
    study_runs = json.loads((study / "results.json").read_text())["runs"]
    assert {r["controller"] for r in study_runs if r["group"] == "mc"} == {"pid", LAW}


def test_plugin_kernel_runs_on_the_batch_engine_bitwise_as_in_process(installed: Path) -> None:
    proc = _run(sys.executable, "-m", "arm_controller.cli.experiment", "--engine", "batch",
                "--controllers", f"pid,{LAW}",
                "--trajectories", "periodic", "--duration", "0.1", "--format", "json", "--no-progress")
    assert proc.stderr.strip() == ""  # no fallback line: the plugin's own step is compiled into the loop
    runs = {r["controller"]: r for r in json.loads(proc.stdout)["runs"]}
    assert runs["pid"]["engine"] == "batch" and runs[LAW]["engine"] == "batch"
    assert runs[LAW]["rmse"] == _experiment("inprocess", None)["rmse"]
    plant = load_plant(config_dir(), {"duration": 0.1, "seed": 0})
    for trajectory in ("periodic", "aperiodic", "pick_and_place"):
        control = load_controller(config_dir(), LAW, {"trajectory": trajectory})
        (outcome,) = run_batch([Job(plant, control)], record=True)
        local = run_inprocess(plant, control)
        assert outcome.result is not None and set(outcome.result.signals) == set(local.signals)
        for name, values in local.signals.items():
            assert np.array_equal(outcome.result[name].view(np.int64), values.view(np.int64)), (trajectory, name)


def test_plugin_runs_on_the_three_link_arm_bitwise_in_both_engines(installed: Path) -> None:
    """A third-party law on another arm: its model-based step over the URDF's chain (config/arms/three_link/)."""
    arm = config_dir() / "arms" / "three_link"
    plant = load_plant(arm, {"duration": 0.3, "seed": 2})
    control = load_controller(arm, LAW, {"trajectory": "aperiodic"})
    local = run_inprocess(plant, control)
    (outcome,) = run_batch([Job(plant, control)], record=True)
    assert outcome.result is not None and set(outcome.result.signals) == set(local.signals)
    for name, values in local.signals.items():
        assert values.shape == (plant.steps, 3)
        assert np.array_equal(outcome.result[name].view(np.int64), values.view(np.int64)), name
    assert np.abs(local["position"] - local["reference_position"]).max() < 0.05


@pytest.mark.parametrize("engine", ["graph", "composed"])
def test_plugin_runs_on_the_three_link_arm_through_the_graph_bitwise_as_in_process(
        installed: Path, tmp_path: Path, engine: str) -> None:
    """The plugin's law as a controller node on three joints (0.1 s), its bag replayed to the same commands."""
    arm = config_dir() / "arms" / "three_link"
    plant = load_plant(arm, {"duration": 0.1, "seed": 2})
    control = load_controller(arm, LAW, {"trajectory": "aperiodic"})
    local = run_inprocess(plant, control)
    result, bag = run_graph(plant, control, tmp_path / "runs", composed=engine == "composed")
    assert set(result.signals) == set(local.signals)
    for name, values in local.signals.items():
        assert result[name].shape == values.shape == (plant.steps, 3), name
        assert np.array_equal(result[name].view(np.int64), values.view(np.int64)), name
    replay = _run(str(BIN / "arm-replay"), str(bag), "--controller", LAW).stdout
    assert "joint3: max |diff| = 0," in replay and "identical (bitwise): yes" in replay, replay


def test_the_plugin_template_test_passes_on_the_example(installed: Path) -> None:
    """docs/plugins.md's template test, run as a plugin author runs it, on the installed example."""
    proc = _run(sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                str(EXAMPLE / "tests"), timeout=TIMEOUT)
    assert " passed" in proc.stdout and "failed" not in proc.stdout, proc.stdout


def test_the_plugin_is_tuned_with_both_objectives(installed: Path, tmp_path: Path) -> None:
    """arm-tune takes any law whose config declares tunable fields: the example's kp and kd."""
    out = tmp_path / "design"
    proc = _run(str(BIN / "arm-tune"), "--controller", LAW, "--trials", "10", "--duration", "0.2", "--workers", "1",
                "--out", str(out), "--no-progress")
    best = json.loads((out / "best.json").read_text())
    assert set(best["best"]["overrides"]) == {"kp", "kd"}, best
    assert best["trials"]["complete"] >= 10 and (out / "params" / f"{LAW}.yaml").is_file(), proc.stdout
    # The paper has no row for the plugin: calibration names the row to match, or says it needs one.
    refused = subprocess.run([str(BIN / "arm-tune"), "--controller", LAW, "--objective", "calibration",
                              "--out", str(tmp_path / "none")], capture_output=True, text=True, timeout=TIMEOUT,
                             check=False)
    assert refused.returncode == 2 and refused.stderr.strip().count("\n") == 0, refused.stderr
    assert "--paper-row" in refused.stderr and "computed_torque" in refused.stderr, refused.stderr
    calibrated = tmp_path / "calibration"
    _run(str(BIN / "arm-tune"), "--controller", LAW, "--objective", "calibration", "--paper-row", "nftsmc_arbnn",
         "--trials", "3", "--duration", "0.2", "--workers", "1", "--out", str(calibrated), "--no-progress")
    cells = json.loads((calibrated / "best.json").read_text())["best"]["cells"]
    assert len(cells) == 8 and all(c["paper"] > 0 for c in cells)
