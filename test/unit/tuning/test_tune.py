"""arm-tune: the search space, the objectives, the params directory, determinism, bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import optuna
import pytest

from arm_controller.cli import tune as tune_cli
from arm_controller.paths import config_dir
from arm_controller.tuning.objectives import CELLS, Calibration, Design, RunMetrics
from arm_controller.tuning.run import TuneSettings, best_trial, open_study, set_parameters, tune, write_params
from arm_controller.tuning.space import check_controller, dimensions_of, overrides_from, parse_ranges, space_for
from arm_sim.params import ConfigError, read_parameter_file

ROOT = Path(__file__).resolve().parents[3]


def test_space_follows_each_law() -> None:
    assert [check_controller(n) for n in ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")]  # every paper law
    assert [d.symbol for d in space_for("pid")] == ["kp", "ki", "kd"]
    assert [d.symbol for d in space_for("nftsmc")] == ["delta", "eta"]
    assert [d.symbol for d in space_for("nftsmc_tde")] == ["delta", "rho"]
    assert [d.symbol for d in space_for("nftsmc_arbnn", ("varpi", "nn_width"))] == [
        "delta", "rho", "varphi", "varpi", "nn_width"]
    rho = space_for("nftsmc_tde", (), parse_ranges(["rho=0.01:5"]))[1]
    assert (rho.low, rho.high, rho.field, rho.names) == (0.01, 5.0, "tde_error_bound", ("rho_1", "rho_2"))
    params = {"delta_1": 0.5, "delta_2": 0.25, "rho_1": 1.0, "rho_2": 2.0}
    assert overrides_from(params, space_for("nftsmc_tde")) == {"delta": (0.5, 0.25), "tde_error_bound": (1.0, 2.0)}


def test_the_space_has_one_parameter_per_joint_of_the_arm() -> None:
    rho = space_for("nftsmc_tde", joints=6)[1]
    assert rho.names == tuple(f"rho_{j}" for j in range(1, 7))
    assert rho.describe() == space_for("nftsmc_tde")[1].describe()  # a study's recorded space as before
    eta = space_for("nftsmc", (), parse_ranges(["eta=1:100", "eta_6=1000:30000"]), joints=6)[1]
    assert [eta.range_of(j) for j in (1, 5, 6)] == [(1.0, 100.0), (1.0, 100.0), (1000.0, 30000.0)]
    assert eta.describe() == "eta (lumped_bound) per joint in [1, 100], eta_6 in [1000, 30000], log"
    with pytest.raises(ConfigError, match="eta_7: eta has joints 1 to 6"):
        space_for("nftsmc", (), {"eta_7": (1.0, 2.0)}, joints=6)
    ur5e = TuneSettings(controller="pid", objective=Design(), config=config_dir() / "arms" / "ur5e")
    assert [len(d.names) for d in ur5e.dims] == [6, 6, 6]


def test_the_space_is_what_the_config_declares() -> None:
    """The paper's laws declare their space in field metadata, as a plugin does: nothing else lists it."""
    from arm_controller.controllers.config import ProposedConfig

    dims = {d.symbol: d for d in dimensions_of(ProposedConfig)}
    assert [s for s, d in dims.items() if d.default] == ["delta", "rho", "varphi"]
    assert [s for s, d in dims.items() if not d.default] == ["initial_velocity", "varpi", "nn_width",
                                                            "nn_learning_rate"]
    assert (dims["varphi"].field, dims["varphi"].low, dims["varphi"].high, dims["varphi"].joints) == (
        "nn_error_bound", 1e-6, 1.0, 2)
    assert dims["nn_width"].names == ("nn_width",) and dims["initial_velocity"].choices == ("reference", "zero")


@pytest.mark.parametrize(("call", "option"), [
    (lambda: space_for("bogus_law"), "--controller"),
    (lambda: space_for("nftsmc", ("varpi",)), "--tune"),
    (lambda: space_for("nftsmc_arbnn", ("bogus",)), "--tune"),
    (lambda: space_for("nftsmc", (), {"rho": (0.1, 1.0)}), "--range"),
    (lambda: parse_ranges(["rho=1:0.5"]), "--range"),
    (lambda: parse_ranges(["rho=0:1"]), "--range"),
    (lambda: parse_ranges(["rho"]), "--range"),
])
def test_space_refuses_what_the_law_lacks(call, option) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError) as info:
        call()
    assert info.value.key == option


def _runs(scale: float = 1.0) -> list[RunMetrics]:
    return [RunMetrics("periodic", (1e-5 * scale, 4e-5 * scale), (0.07, 0.07), (9.0, 2.0), (4000.0, 100.0)),
            RunMetrics("aperiodic", (1e-4 * scale, 4e-4 * scale), (0.008, 0.005), (13.0, 2.0), (100.0, 6000.0))]


def test_design_value_and_constraints() -> None:
    design = Design(max_torque_rms=12.0, max_chattering=5000.0)
    # Geometric mean of 1e-5, 4e-5, 1e-4, 4e-4 = 2e-5 * sqrt(10)... computed by hand: (16e-18)^(1/4) * 10^(1/4)
    assert design.value("nftsmc", _runs()) == pytest.approx((1e-5 * 4e-5 * 1e-4 * 4e-4) ** 0.25)
    assert design.value("nftsmc", _runs(2.0)) == pytest.approx(2 * design.value("nftsmc", _runs()))
    c = design.constraints(_runs())
    assert c["torque_rms"] == pytest.approx(13.0 / 12.0 - 1.0) and c["torque_rms"] > 0
    assert c["chattering"] == pytest.approx(6000.0 / 5000.0 - 1.0)
    assert all(v <= 0 for v in Design(20.0, 10_000.0).constraints(_runs()).values())


def test_design_bounds_per_joint_and_the_effort_limits() -> None:
    # Three joints: bounds one per joint, and the peak |torque| against the arm's limits.
    runs = [RunMetrics("periodic", (1e-5, 2e-5, 4e-5), (0.1, 0.1, 0.1), (50.0, 20.0, 2.0), (9e4, 1e4, 3e3),
                       peak_torque=(120.0, 60.0, 30.0)),
            RunMetrics("aperiodic", (1e-5, 2e-5, 4e-5), (0.1, 0.1, 0.1), (40.0, 25.0, 1.0), (8e4, 1e4, 2e3),
                       peak_torque=(100.0, 70.0, 14.0))]
    design = Design((150.0, 150.0, 28.0), (125_000.0, 125_000.0, 23_000.0), (150.0, 150.0, 28.0))
    c = design.constraints(runs)
    assert c["effort"] == pytest.approx(30.0 / 28.0 - 1.0) and c["effort"] > 0  # joint 3 over its 28 N m
    assert c["torque_rms"] == pytest.approx(50.0 / 150.0 - 1.0)
    assert c["chattering"] == pytest.approx(9e4 / 125_000.0 - 1.0)
    assert design.value("nftsmc", runs) == pytest.approx((1e-5 * 2e-5 * 4e-5) ** (1 / 3))
    assert "effort" not in Design().constraints(_runs())  # no limits given: no bound, the study settings as before
    assert Design().settings() == {"objective": "design", "max_torque_rms": 12.0, "max_chattering": 10_000.0}
    assert design.settings()["max_effort"] == [150.0, 150.0, 28.0]
    # A trial recorded before the peak was (no peak_torque) reads back.
    assert RunMetrics.from_dict(runs[0].as_dict()) == runs[0]
    old = {k: v for k, v in runs[0].as_dict().items() if k != "peak_torque"}
    assert RunMetrics.from_dict(old).peak_torque == ()


def test_calibration_is_zero_on_the_paper_and_grows_off_it() -> None:
    from arm_controller.analysis.paper import paper_rmse

    def paper_runs(factor: float) -> list[RunMetrics]:
        out = []
        for t in ("periodic", "aperiodic"):
            p = paper_rmse(t, "nftsmc_tde")
            assert p is not None
            out.append(RunMetrics(t, tuple(factor * x for x in p["position"]), p["velocity"],  # type: ignore[arg-type]
                                  (1.0, 1.0), (1.0, 1.0)))
        return out

    full = Calibration()
    assert len(full.cells()) == len(CELLS) == 8
    assert full.value("nftsmc_tde", paper_runs(1.0)) == pytest.approx(0.0, abs=1e-24)
    # Positions twice the paper's, velocities equal: half the cells at ln(2)^2.
    assert full.value("nftsmc_tde", paper_runs(2.0)) == pytest.approx(math.log(2) ** 2 / 2)
    assert Calibration(("position",)).value("nftsmc_tde", paper_runs(2.0)) == pytest.approx(math.log(2) ** 2)
    ratios = {c.label: r for c, _, _, r in full.ratios("nftsmc_tde", paper_runs(2.0))}
    assert ratios["periodic J1 position"] == pytest.approx(2.0)
    assert ratios["aperiodic J2 velocity"] == pytest.approx(1.0)


def test_set_parameters_keeps_comments_and_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "nftsmc_tde.yaml"
    path.write_text((config_dir() / "nftsmc_tde.yaml").read_text())
    values = {"delta": (0.1234567890123, 3e-05), "tde_error_bound": (1.0, 23.5), "initial_velocity": "reference"}
    set_parameters(path, values)
    read = read_parameter_file(path, "controller")
    assert tuple(read["delta"]) == values["delta"] and tuple(read["tde_error_bound"]) == (1.0, 23.5)
    assert read["initial_velocity"] == "reference"
    assert "# delta: reaching margin" in path.read_text()


def _settings(tmp_path: Path, **kw: object) -> TuneSettings:
    base: dict[str, object] = {
        "controller": "nftsmc_tde", "objective": Design(1e3, 1e7), "trials": 4, "workers": 2, "duration": 0.05,
        "config": config_dir(), "out": tmp_path, "storage": f"sqlite:///{tmp_path / 'study.db'}",
        "study_name": "t", "seed": 3}
    base.update(kw)
    return TuneSettings(**base)  # type: ignore[arg-type]


def test_trials_are_deterministic_given_the_seed(tmp_path: Path) -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    outcome = []
    for name in ("a", "b", "c"):
        settings = _settings(tmp_path / name, workers=1, seed=3 if name != "c" else 4)
        study = open_study(settings)
        tune(settings, study)
        outcome.append([(t.params, t.value) for t in study.trials])
    assert outcome[0] == outcome[1]
    assert [p for p, _ in outcome[0]] != [p for p, _ in outcome[2]]
    assert len(outcome[0]) == 4 and all(v is not None and v > 0 for _, v in outcome[0])


def test_resume_goes_on_to_the_total_and_refuses_other_settings(tmp_path: Path) -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    settings = _settings(tmp_path, trials=2)
    tune(settings, open_study(settings))
    more = _settings(tmp_path, trials=4)
    study = open_study(more)
    tune(more, study)
    assert len(study.trials) == 4
    with pytest.raises(ConfigError, match=r"--study-name.*duration_s"):
        open_study(_settings(tmp_path, duration=0.1))


def test_params_dir_repeats_the_best_trial(tmp_path: Path) -> None:
    """The written directory is taken by arm-experiment, which prints the best trial's RMSE."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    settings = _settings(tmp_path, objective=Calibration(), trials=3, duration=0.1, run_seed=5)
    study = open_study(settings)
    tune(settings, study)
    best = best_trial(study)
    assert best is not None
    target = write_params(settings, best, tmp_path / "params")
    out = subprocess.run([sys.executable, "-m", "arm_controller.cli.experiment", "--engine", "inprocess",
                          "--config-dir", str(target), "--controllers", "nftsmc_tde", "--format", "json",
                          "--no-progress"], check=False, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    runs = {r["trajectory"]: r for r in json.loads(out.stdout)["runs"]}
    assert {r["seed"] for r in runs.values()} == {5} and {r["duration_s"] for r in runs.values()} == {0.1}
    for recorded in best.user_attrs["runs"]:
        got = runs[recorded["trajectory"]]["rmse"]
        assert got["position"] == recorded["position"] and got["velocity"] == recorded["velocity"]


def test_cli_writes_params_and_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = tune_cli.main(["--controller", "nftsmc", "--trials", "2", "--workers", "1", "--duration", "0.05",
                          "--max-torque-rms", "1000", "--max-chattering", "1e7", "--out", str(out), "--no-progress"])
    assert code == 0
    text = capsys.readouterr().out
    assert "best: trial" in text and f"params: {out / 'params'}" in text
    data = json.loads((out / "best.json").read_text())
    assert data["trials"]["finished"] == 2 and set(data["best"]["overrides"]) == {"delta", "lumped_bound"}
    k = data["best"]["switching_gain"]
    assert k == pytest.approx([a + b for a, b in zip(data["best"]["overrides"]["delta"],
                                                      data["best"]["overrides"]["lumped_bound"], strict=True)])
    assert (out / "params" / "nftsmc.yaml").exists() and (out / "study.db").exists()


@pytest.mark.parametrize(("args", "option"), [
    (["--controller", "bogus"], "--controller"),
    (["--objective", "calibration", "--controller", "nftsmc", "--paper-row", "bogus"], "--paper-row"),
    (["--paper-row", "pid"], "--paper-row"),
    (["--objective", "fast"], "--objective"),
    (["--trials", "0"], "--trials"),
    (["--workers", "0"], "--workers"),
    (["--duration", "-1"], "--duration"),
    (["--max-chattering", "0"], "--max-chattering"),
    (["--objective", "calibration", "--cells", "torque"], "--cells"),
    (["--tune", "varpi", "--controller", "nftsmc"], "--tune"),
    (["--range", "rho=2:1"], "--range"),
    (["--storage", "ftp://x"], "--storage"),
    (["--scheduler", "not an address"], "--scheduler"),
    (["--engine", "warp"], "--engine"),
    (["--seed", "-3"], "--seed"),
    (["--max-effort", "150,150,28"], "--max-effort"),  # the paper's arm has 2 joints
    (["--max-effort", "150,x"], "--max-effort"),
    (["--max-torque-rms", "10,10,10"], "--max-torque-rms"),
    (["--max-chattering", ""], "--max-chattering"),
    (["--max-effort", "1,2,3", "--config-dir", str(config_dir() / "arms" / "ur5e")], "--max-effort"),
    (["--objective", "calibration", "--config-dir", str(config_dir() / "arms" / "ur5e")], "--objective"),
])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                         option: str) -> None:
    assert tune_cli.main([*args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"arm-tune: parameter '{option}'"), err


@pytest.mark.parametrize("controller", ["nftsmc", "nftsmc_tde", "nftsmc_arbnn"])
def test_batch_and_inprocess_evaluations_agree(controller: str) -> None:
    # The tuning's default engine (compiled) gives the in-process numbers, to the bit.
    from arm_controller.engines.experiment import load_controller, load_plant
    from arm_controller.tuning.objectives import ENGINES, metrics_of

    plant = load_plant(config_dir(), {"duration": 0.2})
    control = load_controller(config_dir(), controller, {"trajectory": "periodic", "delta": [0.3, 0.2]})
    batch, local = (metrics_of(ENGINES[name](plant, control)) for name in ("batch", "inprocess"))
    assert batch == local and math.isfinite(batch.position[0])


def test_redact_masks_every_password() -> None:
    from arm_controller.tuning.run import redact

    assert redact("postgresql://user:secret@127.0.0.1:1/db") == "postgresql://user:***@127.0.0.1:1/db"
    assert redact("x --storage mysql+pymysql://u:p%40ss@h/d y") == "x --storage mysql+pymysql://u:***@h/d y"
    assert redact("postgresql://u@/db?host=/tmp/s&password=secret") == "postgresql://u@/db?host=/tmp/s&password=***"
    assert redact("sqlite:///a/b.db journal:/x.log") == "sqlite:///a/b.db journal:/x.log"


def test_a_password_in_the_storage_url_is_never_shown(tmp_path: Path) -> None:
    """Before: the password was on stderr and in best.json's storage and command."""
    out = tmp_path / "run"
    for url in ("postgresql://user:secret@127.0.0.1:1/db", "postgresql://user@127.0.0.1:1/db?password=secret"):
        done = subprocess.run([sys.executable, "-m", "arm_controller.cli.tune", "--trials", "1", "--duration", "0.05",
                               "--storage", url, "--out", str(out)], check=False, cwd=ROOT, capture_output=True,
                              text=True, timeout=180)
        assert done.returncode == 2
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1, lines
        assert lines[0].startswith("arm-tune: parameter '--storage': cannot open postgresql://user"), lines
        assert "***" in lines[0]
        files = [p.read_text(errors="replace") for p in tmp_path.rglob("*") if p.is_file()]
        assert not any("secret" in text for text in (done.stdout, done.stderr, *files))
