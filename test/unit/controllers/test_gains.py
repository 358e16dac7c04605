"""arm_controller.controllers.gains: the switching-gain bounds from the paper's stability conditions, and arm-gains."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from arm_controller.cli.common import EXIT_BAD_INPUT
from arm_controller.cli.gains import main
from arm_controller.controllers.config import NFTSMCConfig, ProposedConfig
from arm_controller.controllers.gains import parse_trajectories, stability_bounds
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig


@pytest.fixture(scope="module")
def bounds() -> dict[str, dict[str, tuple[float, float]]]:
    return {t: stability_bounds(PlantConfig(), t) for t in ("periodic", "aperiodic")}


def test_the_shipped_gains_are_the_bounds_rounded_up(bounds: dict[str, dict[str, tuple[float, float]]]) -> None:
    """eta to a whole number, rho to 0.1, varphi to the next power of ten, over both trajectories."""
    shipped = {"eta": NFTSMCConfig().lumped_bound, "rho": ProposedConfig().tde_error_bound,
               "varphi": ProposedConfig().nn_error_bound}
    for name, gain in shipped.items():
        for j in range(2):
            worst = max(b[name][j] for b in bounds.values())
            if name == "varphi":
                assert gain[j] == pytest.approx(10.0 ** math.ceil(math.log10(worst))), (j, worst, gain[j])
            else:
                assert worst <= gain[j] < worst + {"eta": 1.0, "rho": 0.1}[name], (name, j, worst, gain[j])


def test_an_ideal_plant_needs_no_switching(bounds: dict[str, dict[str, tuple[float, float]]]) -> None:
    ideal = dataclasses.replace(PlantConfig(), enable_model_error=False, enable_friction=False,
                                enable_disturbance=False, enable_payload=False, enable_backlash=False)
    assert stability_bounds(ideal, "periodic", samples=201) == {k: (0.0, 0.0) for k in ("eta", "rho", "varphi")}
    for b in bounds.values():  # and the real one needs some on every joint
        assert all(x > 0.0 for pair in b.values() for x in pair)


def test_a_longer_delay_needs_larger_tde_and_nn_bounds() -> None:
    short = stability_bounds(PlantConfig(), "periodic", delay=1, samples=2001)
    long = stability_bounds(PlantConfig(), "periodic", delay=10, samples=2001)
    assert long["eta"] == short["eta"]  # NFTSMC has no delay
    for name in ("rho", "varphi"):
        assert all(lg > sh for lg, sh in zip(long[name], short[name], strict=True)), name


def test_parse_trajectories() -> None:
    assert parse_trajectories(" periodic, aperiodic ,") == ["periodic", "aperiodic"]
    for text, fragment in (("circle", "'circle'"), (" , ", "empty list")):
        with pytest.raises(ConfigError) as info:
            parse_trajectories(text)
        assert info.value.key == "--trajectories" and fragment in str(info.value)


def test_arm_gains_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--trajectories", "aperiodic", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["aperiodic"] and set(out["aperiodic"]) == {"eta", "rho", "varphi"}
    assert out["aperiodic"]["eta"][1] == pytest.approx(29.768, abs=1e-3)


def test_arm_gains_prints_a_table_with_units_by_default(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--delay", "2"]) == 0
    title, header, rule, *rows = capsys.readouterr().out.splitlines()
    assert "L = 2 sample(s) = 0.2 ms" in title
    assert header.split() == ["bound", "condition", "parameter", "unit", "periodic", "J1", "periodic", "J2",
                              "aperiodic", "J1", "aperiodic", "J2"]
    assert [r.split()[0] for r in rows] == ["eta", "rho", "varphi"]
    assert all("rad/s^2" in r for r in rows) and "lumped_bound" in rows[0] and "tde_error_bound" in rows[1]
    expected = stability_bounds(PlantConfig(), "aperiodic", 2)["rho"][1]
    assert float(rows[1].split()[-1]) == pytest.approx(expected, rel=1e-3)
    assert all(len(r) <= len(rule) for r in (header, *rows))


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--delay", "0"], "--delay"),  # the controller's tde_delay range, [1, 1000]
    (["--delay", "1001"], "[1, 1000]"),
    (["--trajectories", "circle"], "'circle'"),
])
def test_arm_gains_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str],
                                                     fragment: str) -> None:
    assert main(argv) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("arm-gains: ") and fragment in lines[0], lines
