"""The batch engine (arm_controller/engines/batch.py, loop.py) against the in-process engine.

The batch loop compiles the laws' and the plant's own functions, so every paper law is
compared sample by sample, bit for bit, with the in-process engine on every trajectory
and with every switch of the plant config, the laws' options, and the CLI's --seeds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_controller.analysis.metrics import score_run
from arm_controller.cli import experiment as experiment_cli
from arm_controller.controllers import ControllerPlugin, registry
from arm_controller.controllers.base import PAPER_TERMS, CompiledController, LawKernel
from arm_controller.controllers.blocks.rbf import frobenius
from arm_controller.controllers.config import PIDConfig, controller_type_field
from arm_controller.controllers.pid import PIDController
from arm_controller.controllers.pid import kernel as pid
from arm_controller.engines import experiment
from arm_controller.engines.batch import Job, run_batch, unsupported
from arm_controller.engines.experiment import load_controller, load_plant, parse_seeds
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.paths import config_dir
from arm_controller.result import RunResult
from arm_controller.trajectories import TRAJECTORIES, ReferenceSample
from arm_sim import jit
from arm_sim.params import ConfigError

PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")
CONFIG = config_dir()


def _job(controller: str, trajectory: str, duration: float = 0.2, seed: int = 5,
         plant: dict[str, Any] | None = None, control: dict[str, Any] | None = None) -> Job:
    return Job(load_plant(CONFIG, {"duration": duration, "seed": seed, **(plant or {})}),
               load_controller(CONFIG, controller, {"trajectory": trajectory, **(control or {})}))


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x).view(np.int64)


def _assert_same(local: RunResult, batch: RunResult, label: str) -> None:
    assert batch.steps == local.steps, label
    assert np.array_equal(_bits(batch.time), _bits(local.time)), label
    assert set(batch.signals) == set(local.signals), label
    for name in local.signals:
        assert np.array_equal(_bits(batch[name]), _bits(local[name])), f"{label}: {name} differs"
    assert batch.records_weights == local.records_weights, label
    assert np.array_equal(_bits(batch.nn_weight_norm), _bits(local.nn_weight_norm)), label  # math.hypot's steps


def _compare(jobs: Sequence[Job], labels: Sequence[str]) -> int:
    """Batch and in-process runs of ``jobs`` agree; returns how many of them failed (diverged)."""
    failed = 0
    outcomes = list(run_batch(jobs, record=True, chunk=7))  # several chunks
    assert len(outcomes) == len(jobs)
    for job, outcome, label in zip(jobs, outcomes, labels, strict=True):
        try:
            local = run_inprocess(job.plant, job.controller)
        except RunFailed as exc:  # the batch run fails at the same step, with the same message
            assert outcome.error == str(exc) and outcome.scores is None, label
            failed += 1
            continue
        assert outcome.error is None and outcome.result is not None, label
        _assert_same(local, outcome.result, label)
        assert outcome.scores == score_run(local), label  # every RMSE cell, exactly
    return failed


def test_every_law_on_every_trajectory_is_bitwise_the_in_process_run() -> None:
    cells = [(c, t) for t in TRAJECTORIES for c in PAPER_LAWS]
    assert _compare([_job(c, t) for c, t in cells], [f"{c}/{t}" for c, t in cells]) == 0


# Every switch of the plant config (arm_sim/plant.py, config/plant.yaml), away from its default.
PLANT_SWITCHES: dict[str, dict[str, Any]] = {
    "no model error": {"enable_model_error": False},
    "model error 0.5": {"model_error": 0.5},
    "no friction": {"enable_friction": False},
    "friction": {"viscous_friction": 0.8, "coulomb_friction": 0.5},
    "no noise": {"enable_disturbance": False},
    "noise bound": {"disturbance_bound": (0.2, 0.05)},
    "no payload": {"enable_payload": False},
    "payload x2, faster": {"payload_scale": 2.0, "payload_frequency": 7.0, "payload_amplitude": (1.0, -0.4)},
    "switched payload": {"payload_mode": "switched", "payload_grasp": 0.05, "payload_release": 0.15,
                         "payload_torque": (2.0, -1.0)},
    "no backlash": {"enable_backlash": False},
    "wide backlash": {"backlash_width": 0.8},
    "dt 5e-4": {"dt": 5e-4},
    "all off": {"enable_model_error": False, "enable_friction": False, "enable_disturbance": False,
                "enable_payload": False, "enable_backlash": False},
}


def test_every_plant_switch_is_bitwise_the_in_process_run() -> None:
    names = list(PLANT_SWITCHES)
    jobs = [_job(c, "periodic" if i % 2 else "aperiodic", plant=PLANT_SWITCHES[n], seed=i)
            for i, n in enumerate(names) for c in PAPER_LAWS]
    assert _compare(jobs, [f"{n}/{c}" for n in names for c in PAPER_LAWS]) == 0


# Options of the laws (config/*.yaml) that change which code runs.
LAW_OPTIONS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("pid", {"initial_velocity": "reference", "kp": (40.0, 70.0), "ki": (0.0, 5.0)}),
    ("nftsmc", {"initial_velocity": "reference"}),
    ("nftsmc", {"switching": "saturation", "boundary_layer": 0.01, "lumped_bound": (1.0, 2.0)}),
    ("nftsmc_tde", {"tde_alignment": "backward"}),
    ("nftsmc_tde", {"tde_delay": 3}),
    ("nftsmc_tde", {"tde_delay": 10, "tde_alignment": "backward", "switching": "saturation"}),
    ("nftsmc_arbnn", {"enable_nn": False}),
    ("nftsmc_arbnn", {"varpi": (0.0, 0.0)}),
    ("nftsmc_arbnn", {"nn_inputs": "error", "nn_width": 0.3, "nn_learning_rate": 20.0, "nn_leakage": 0.1}),
    ("nftsmc_arbnn", {"nn_centres": (-2.0, 0.25, 3.0), "tde_delay": 2, "initial_velocity": "reference"}),
    ("nftsmc_arbnn", {"p": 7, "l": 5, "alpha": 1.7, "c1": (300.0, 90.0), "c2": (9.0, 4.0), "m2": 1.1}),
)


def test_law_options_are_bitwise_the_in_process_run() -> None:
    jobs = [_job(c, "aperiodic", control=o, seed=i) for i, (c, o) in enumerate(LAW_OPTIONS)]
    assert _compare(jobs, [f"{c} {o}" for c, o in LAW_OPTIONS]) <= 1  # a long TDE delay may diverge


def test_pick_and_place_moves_and_payload_are_bitwise_the_in_process_run() -> None:
    # 1.6 s: the grasp at 1 s and the first minimum-jerk move from 1.5 s.
    plant = {"payload_mode": "switched", "payload_grasp": 1.0, "payload_release": 5.5}
    assert _compare([_job("nftsmc_arbnn", "pick_and_place", duration=1.6, plant=plant)], ["pick_and_place"]) == 0


def test_a_diverging_run_fails_as_in_process_and_the_others_go_on() -> None:
    bad = _job("pid", "periodic", duration=0.5, control={"kp": (1e12, 1e12)})
    good = _job("nftsmc", "periodic", duration=0.5)
    with pytest.raises(RunFailed) as caught:
        run_inprocess(bad.plant, bad.controller)
    failed, fine = run_batch([bad, good])
    assert failed.scores is None and failed.error == str(caught.value)
    assert fine.error is None and fine.scores == score_run(run_inprocess(good.plant, good.controller))


def test_arrays_mode_gives_the_study_its_arrays() -> None:
    job = _job("nftsmc_arbnn", "periodic")
    (outcome,) = run_batch([job], arrays=True)
    local = run_inprocess(job.plant, job.controller)
    assert outcome.position_error is not None and outcome.effort is not None and outcome.time is not None
    assert np.array_equal(_bits(outcome.position_error), _bits(local["position"] - local["reference_position"]))
    assert np.array_equal(_bits(outcome.effort), _bits(local["effort"]))
    assert np.array_equal(_bits(outcome.time), _bits(local.time))
    assert outcome.result is None


# ---------------------------------------------------------------- plugins without a kernel


@dataclass(frozen=True)
class _MyPIDConfig(PIDConfig):
    controller_type: str = controller_type_field("my_pid")


@dataclass(frozen=True)
class _NoKernelConfig(PIDConfig):
    controller_type: str = controller_type_field("no_kernel")


@dataclass(frozen=True)
class _PlainPythonConfig(PIDConfig):
    controller_type: str = controller_type_field("plain_python")


_CALLS: dict[str, int] = {}


def _plain_step(p: Any, state: Any, stamp_ns: int, q: Any, reference: Any, out: Any) -> float:
    """PID's step, counting its calls in a dict: plain Python that numba cannot compile."""
    _CALLS["step"] = _CALLS.get("step", 0) + 1
    return float(pid.step.py_func(p, state, stamp_ns, q, reference, out))


def _plain_initial(p: Any) -> Any:
    return pid.initial.py_func(p)


PLAIN_KERNEL = LawKernel(pid.pack, _plain_initial, _plain_step, pid.sample_gap.py_func)


class _PlainPython(CompiledController):
    def __init__(self, config: _PlainPythonConfig) -> None:
        super().__init__(config, PLAIN_KERNEL, PAPER_TERMS)


@pytest.fixture
def plugins(monkeypatch: pytest.MonkeyPatch) -> None:
    """Three plugins: one reusing the compiled PID (its kernel), one with no kernel, one numba cannot compile."""
    class Loaded:  # an entry point that loads the plugin given
        def __init__(self, plugin: ControllerPlugin) -> None:
            self.plugin, self.value = plugin, f"test:{plugin.name}"

        def load(self) -> ControllerPlugin:
            return self.plugin

    installed = dict(registry._registrations())
    for plugin in (ControllerPlugin("my_pid", _MyPIDConfig, PIDController, PAPER_TERMS, kernel=pid.KERNEL),
                   ControllerPlugin("no_kernel", _NoKernelConfig, PIDController, PAPER_TERMS),
                   ControllerPlugin("plain_python", _PlainPythonConfig, _PlainPython, PAPER_TERMS,
                                    kernel=PLAIN_KERNEL)):
        installed[plugin.name] = (registry.Registration(plugin.name, "test", "0", Loaded(plugin)),)  # type: ignore[arg-type]
    monkeypatch.setattr(registry, "_registrations", lambda: installed)


@pytest.mark.usefixtures("plugins")
def test_a_plugin_without_kernel_runs_in_process_and_one_line_says_so() -> None:
    plant = load_plant(CONFIG, {"duration": 0.1})
    specs = [experiment.RunSpec(plant, cfg, CONFIG) for cfg in (
        _NoKernelConfig(kp=(30.0, 30.0)), _MyPIDConfig(kp=(30.0, 30.0)), PIDConfig(kp=(30.0, 30.0)),
        _NoKernelConfig(trajectory="aperiodic"))]
    assert unsupported(specs[0].controller) == "no_kernel has no compiled kernel"
    assert unsupported(specs[1].controller) is None
    lines: list[str] = []
    summaries, failures = experiment.run_batch(specs, lines.append)
    assert failures == []
    assert lines == ["batch engine: no_kernel has no compiled kernel; its runs go through the in-process engine"]
    assert [s.engine for s in summaries] == ["inprocess", "batch", "batch", "inprocess"]
    assert [s.controller for s in summaries] == ["no_kernel", "my_pid", "pid", "no_kernel"]
    # The same law, compiled or not, scores the same.
    assert summaries[0].scores == summaries[1].scores == summaries[2].scores


@pytest.mark.usefixtures("plugins")
def test_a_kernel_numba_cannot_compile_runs_in_process_at_python_speed_and_one_line_says_so() -> None:
    plant = load_plant(CONFIG, {"duration": 0.05})
    specs = [experiment.RunSpec(plant, cfg, CONFIG) for cfg in (_PlainPythonConfig(), PIDConfig())]
    reason = unsupported(specs[0].controller)
    assert reason is not None and reason.startswith("plain_python's kernel does not compile (")
    lines: list[str] = []
    _CALLS.clear()
    summaries, failures = experiment.run_batch(specs, lines.append)
    assert failures == []
    assert lines == [f"batch engine: {reason}; its runs go through the in-process engine"]
    assert [s.engine for s in summaries] == ["inprocess", "batch"]
    assert _CALLS["step"] == plant.steps  # its own Python step, once a sample
    assert summaries[0].scores == summaries[1].scores  # the same math, compiled or not


def test_any_registered_trajectory_runs_in_the_batch_engine(monkeypatch: pytest.MonkeyPatch) -> None:
    class Slow:  # a reference the batch engine has never seen: sampled by its own code
        def sample(self, t: float) -> Any:
            s, c = math.sin(0.3 * t), math.cos(0.3 * t)
            return ReferenceSample((0.2 * s, -0.1 * c), (0.06 * c, 0.03 * s), (-0.018 * s, 0.009 * c))

    monkeypatch.setitem(TRAJECTORIES, "slow", Slow)
    jobs = [dataclasses.replace(j, controller=dataclasses.replace(j.controller, trajectory="slow"))
            for j in (_job(c, "periodic", duration=0.05) for c in PAPER_LAWS)]
    assert all(unsupported(j.controller) is None for j in jobs)
    assert _compare(jobs, list(PAPER_LAWS)) == 0


# ---------------------------------------------------------------- the CLI: --engine batch, --seeds


def test_parse_seeds() -> None:
    assert parse_seeds("0-19") == list(range(20))
    assert parse_seeds("3") == [3]
    assert parse_seeds("5, 1,2-3") == [5, 1, 2, 3]
    for bad in ("", "a", "3-1", "-1", "1,1", "0-3,2", "1.5", "0-200000"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)
    for bad in ("0,,1", "0,1,", ",0", " , "):
        with pytest.raises(ConfigError, match=r"--seeds.*an empty item"):
            parse_seeds(bad)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "arm_controller.cli.experiment", "--no-progress", *args],
                          capture_output=True, text=True, timeout=300, check=False)


def test_cli_batch_equals_inprocess_over_seeds() -> None:
    common = ("--duration", "0.3", "--seeds", "2-3", "--format", "json")
    batch, local = _cli("--engine", "batch", *common), _cli("--engine", "inprocess", *common)
    assert batch.returncode == 0 and local.returncode == 0, batch.stderr + local.stderr
    b, i = json.loads(batch.stdout)["runs"], json.loads(local.stdout)["runs"]
    assert len(b) == len(i) == 2 * 2 * len(PAPER_LAWS)
    assert {r["engine"] for r in b} == {"batch"} and {r["engine"] for r in i} == {"inprocess"}
    assert [r["seed"] for r in b] == [2] * 8 + [3] * 8
    assert set(b[0]) == set(i[0])
    for x, y in zip(b, i, strict=True):
        assert (x["controller"], x["trajectory"], x["seed"], x["steps"]) == (
            y["controller"], y["trajectory"], y["seed"], y["steps"])
        assert x["rmse"] == y["rmse"]  # bitwise: the same floats print the same
    assert b[0]["rmse"] != b[8]["rmse"]  # the seeds differ


def test_cli_seeds_tables_and_bad_input(tmp_path: Path) -> None:
    proc = _cli("--engine", "batch", "--duration", "0.05", "--seeds", "0,7", "--controllers", "pid")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("Table 2") == 1 and "2 seeds 0,7" in proc.stdout  # one pair over the seeds
    proc = _cli("--engine", "batch", "--seed", "1", "--seeds", "0-3")
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        "arm-experiment: parameter '--seeds': given with --seed; use one of them"]
    proc = _cli("--engine", "batch", "--seeds", "4-2")
    assert proc.returncode == 2 and "'--seeds'" in proc.stderr and "A <= B" in proc.stderr
    proc = _cli("--engine", "batch", "--seeds", "0,,1")  # issue 16, item 12: an empty item
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("arm-experiment: parameter '--seeds': got '0,,1': an empty item")
    proc = _cli("--engine", "batch", "--output-dir", str(tmp_path))
    assert proc.returncode == 2 and "the batch engine writes no files" in proc.stderr


def test_graph_runs_of_several_seeds_go_to_one_directory_per_seed(tmp_path: Path) -> None:
    args = experiment_cli.build_parser().parse_args(
        ["--engine", "composed", "--seeds", "0-1", "--duration", "0.01", "--controllers", "pid",
         "--trajectories", "periodic", "--output-dir", str(tmp_path / "out")])
    specs = experiment_cli.plan(args)
    assert [(s.plant.seed, s.output_dir) for s in specs] == [
        (0, tmp_path / "out" / "seed-0"), (1, tmp_path / "out" / "seed-1")]
    (tmp_path / "out" / "seed-1" / "pid-periodic").mkdir(parents=True)
    with pytest.raises(ConfigError, match="already holds run seed-1/pid-periodic"):
        experiment_cli.plan(args)


def test_cache_dir_is_writable_and_follows_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "given"))
    assert jit.cache_dir() == tmp_path / "given"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_dir() == tmp_path / "xdg" / "arm_controller" / "numba"
    assert jit.cache_dir().is_dir()


def test_the_loop_and_the_laws_are_cached_on_disk() -> None:
    list(run_batch([_job("nftsmc_arbnn", "periodic", duration=0.01)]))  # compiled and cached here at the latest
    cached = list(Path(jit.numba.config.CACHE_DIR).rglob("*.nbi"))
    assert any(p.name.startswith("arm_loop_") for p in cached), cached
    assert any(p.name.startswith("kernel.step") for p in cached), cached
    # A new process loads the loop from the cache instead of compiling it.
    code = ("from arm_controller.engines import loop; from arm_controller.engines.batch import Job, run_batch; "
            "from arm_controller.engines.experiment import load_controller, load_plant; "
            "from arm_controller.paths import config_dir as d; "
            "list(run_batch([Job(load_plant(d(), {'duration': 0.01}), load_controller(d(), 'pid', {}))])); "
            "(module,) = loop._LOADED.values(); stats = module.run_span.stats; "
            "print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False,
                          cwd=Path(__file__).resolve().parents[3])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["1", "0"]


def test_weight_norm_is_math_hypot_bit_for_bit() -> None:
    rng = np.random.default_rng(12)
    for n in range(1, 12):
        for scale in (1e-310, 1e-200, 1e-9, 1.0, 3e5, 1e300):
            w = rng.normal(size=(n, 2)) * scale
            assert frobenius(w) == math.hypot(*w.ravel()), (n, scale)
    zero = np.zeros((3, 2))
    assert frobenius(zero) == 0.0
    zero[1, 0] = math.inf
    assert frobenius(zero) == math.inf
    zero[1, 0] = math.nan
    assert math.isnan(frobenius(zero))


def test_composed_runs_of_several_seeds_equal_the_batch_runs(tmp_path: Path) -> None:
    common = ("--seeds", "0-1", "--duration", "0.01", "--controllers", "pid,nftsmc_arbnn", "--trajectories",
              "periodic", "--format", "json")
    composed = _cli("--engine", "composed", "--output-dir", str(tmp_path / "out"), *common)
    batch = _cli("--engine", "batch", *common)
    assert composed.returncode == 0 and batch.returncode == 0, composed.stderr + batch.stderr
    c, b = json.loads(composed.stdout)["runs"], json.loads(batch.stdout)["runs"]
    assert [(r["controller"], r["seed"], r["bag"]) for r in c] == [
        (law, seed, str(tmp_path / "out" / f"seed-{seed}" / f"{law}-periodic"))
        for seed in (0, 1) for law in ("pid", "nftsmc_arbnn")]
    assert [r["rmse"] for r in c] == [r["rmse"] for r in b]
