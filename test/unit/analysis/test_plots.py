"""arm-plot: every figure from short bags (in-process runs written as the graph records them)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest
from bag_helpers import write_result_bag

from arm_controller.analysis import plots
from arm_controller.analysis.metrics import lowpass
from arm_controller.bags.runinfo import load_run
from arm_controller.cli import plot as plot_cli
from arm_controller.controllers import registry
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir

RUNS = (("pid", "periodic"), ("nftsmc_arbnn", "periodic"), ("nftsmc_arbnn", "aperiodic"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    directory = config_dir()
    for controller, trajectory in RUNS:
        plant = load_plant(directory, {"duration": 0.1})
        result = run_inprocess(plant, load_controller(directory, controller, {"trajectory": trajectory}))
        write_result_bag(root / f"{controller}-{trajectory}", result)
    return root


EXPECTED = [
    "fig08-reference-periodic", "fig08-reference-aperiodic",
    "fig09-position-joint1-periodic", "fig10-position-joint2-periodic",
    "fig11-velocity-joint1-periodic", "fig12-velocity-joint2-periodic",
    "fig13-position-joint1-aperiodic", "fig14-position-joint2-aperiodic",
    "fig15-velocity-joint1-aperiodic", "fig16-velocity-joint2-aperiodic",
    "error-periodic", "effort-periodic", "error-aperiodic", "effort-aperiodic",
    "fig17-nn-weights",
]


def test_every_figure(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "figures"
    assert plot_cli.main([str(run_dir), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(out / f"{s}.png") for s in EXPECTED)
    for stem in EXPECTED:
        png = matplotlib.image.imread(out / f"{stem}.png")
        assert png.shape[0] > 300 and png.shape[1] > 600, stem
        assert png.std() > 0.01, f"{stem}.png is blank"


def test_pdf_on_request(run_dir: Path, tmp_path: Path) -> None:
    bag = run_dir / "nftsmc_arbnn-aperiodic"
    runs = plots.label_runs([(load_run(bag)[0], bag)])
    written = plots.plot_reference(runs, tmp_path, pdf=True) + plots.plot_weights(runs, tmp_path, pdf=True)
    assert {p.name for p in written} == {"fig08-reference-aperiodic.png", "fig08-reference-aperiodic.pdf",
                                         "fig17-nn-weights.png", "fig17-nn-weights.pdf"}
    assert all(p.read_bytes().startswith(b"%PDF") for p in written if p.suffix == ".pdf")


def test_colours_are_assigned_per_installed_law() -> None:
    """One colour per installed law, in the registry's order (the paper's four keep theirs)."""
    paper = [plots.colour(c) for c in ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")]
    assert paper == ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e"]
    installed = [plots.colour(c) for c in registry.controller_types()]
    assert len(set(installed)) == len(installed) and plots.REFERENCE_COLOUR not in installed
    assert plots.colour("not_installed") == plots.colour("not_installed")  # stable, no KeyError


def test_bad_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert plot_cli.main([str(tmp_path / "nosuch"), "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such" in err[0]


def test_weights_figure_picks_runs_by_what_they_recorded(run_dir: Path, tmp_path: Path) -> None:
    """Fig. 17 draws any law that records weights, whatever its name, and no law that records none."""
    arbnn = load_run(run_dir / "nftsmc_arbnn-periodic")[0]
    pid = load_run(run_dir / "pid-periodic")[0]
    assert arbnn.records_weights and not pid.records_weights
    renamed = write_result_bag(tmp_path / "bag-other", dataclasses.replace(arbnn, controller="my_adaptive_law"))
    other = load_run(renamed)[0]
    assert other.controller == "my_adaptive_law" and other.records_weights
    runs = plots.label_runs([(other, renamed), (pid, run_dir / "pid-periodic")])
    assert [p.name for p in plots.plot_weights(runs, tmp_path)] == ["fig17-nn-weights.png"]
    assert plots.plot_weights(plots.label_runs([(pid, run_dir / "pid-periodic")]), tmp_path) == []


def _figure_of(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures plots would save, kept open for inspection."""
    figures: list[Any] = []
    monkeypatch.setattr(plots, "_save", lambda fig, out, stem, pdf: figures.append(fig) or [])
    return figures


def test_velocity_figure_draws_the_reference_through_the_measured_velocitys_filter(
        run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _figure_of(monkeypatch)
    bags = [run_dir / f"{c}-periodic" for c in ("pid", "nftsmc_arbnn")]
    runs = plots.label_runs([(load_run(b)[0], b) for b in bags])
    plots.plot_tracking("velocity", "periodic", runs, 0, tmp_path)
    (fig,) = figures
    full = fig.axes[0]
    lines = {line.get_label(): line for line in full.get_lines()}
    raw = next(v for k, v in lines.items() if k.startswith("reference") and "low-passed" not in k)
    filtered = next(v for k, v in lines.items() if "low-passed" in k)
    r = runs[0].result
    np.testing.assert_array_equal(raw.get_ydata(), r["reference_velocity"][:, 0])
    np.testing.assert_array_equal(filtered.get_ydata(), lowpass(r["reference_velocity"], r.dt)[:, 0])
    # The laws are told apart by style as well as colour, and the legend is outside the axes.
    laws = [lines[run.label] for run in runs]
    assert len({(line.get_linestyle(), line.get_marker()) for line in laws}) == len(laws)
    assert full.get_legend() is None and len(fig.legends) == 1
    fig.canvas.draw()  # the constrained layout places the legend when drawn, as when saved
    legend = fig.legends[0].get_window_extent(fig.canvas.get_renderer())
    assert legend.x0 >= full.get_window_extent().x1  # beside (a), not over its curves


def test_a_short_run_says_its_enlargement_moved(run_dir: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _figure_of(monkeypatch)
    bag = run_dir / "nftsmc_arbnn-periodic"
    plots.plot_tracking("position", "periodic", plots.label_runs([(load_run(bag)[0], bag)]), 0, tmp_path)
    title = figures[0].axes[1].get_title(loc="left")
    assert "near t = 0.05 s" in title and "before the paper's t = 6.59 s" in title
    assert plots.zoom_title((6.588, 6.592), 6.59, 10.0) == "(b) partial enlargement near t = 6.59 s"


def test_a_bag_of_three_joints_draws_every_joint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The three-link arm (config/arms/three_link): a tracking figure per joint, the paper's numbers on
    joints 1 and 2 only; the reference, error and effort figures have a panel per joint."""
    arm = config_dir() / "arms" / "three_link"
    result = run_inprocess(load_plant(arm, {"duration": 0.05}), load_controller(arm, "pid", {"trajectory": "periodic"}))
    write_result_bag(tmp_path / "pid-periodic", result)
    out = tmp_path / "figures"
    assert plot_cli.main([str(tmp_path / "pid-periodic"), "--out", str(out)]) == 0
    printed = {Path(p).stem for p in capsys.readouterr().out.split()}
    assert printed == {"reference-periodic", "fig09-position-joint1-periodic", "fig10-position-joint2-periodic",
                       "position-joint3-periodic", "fig11-velocity-joint1-periodic", "fig12-velocity-joint2-periodic",
                       "velocity-joint3-periodic", "error-periodic", "effort-periodic"}
    error = matplotlib.image.imread(out / "error-periodic.png")
    assert error.shape[1] / error.shape[0] > 4.5  # three panels of 5 in side by side (two: 10 in x 2.9 in)
