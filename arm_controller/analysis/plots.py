"""The paper's figures from recorded runs (matplotlib; used by ``arm-plot``, :mod:`arm_controller.cli.plot`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from arm_controller.analysis.metrics import lowpass
from arm_controller.controllers import registry
from arm_controller.result import RunResult, RunStatus

PROG = "arm-plot"

# One colour per controller in every figure, assigned in the order of the installed laws
# (the paper's four first); the reference is black.
REFERENCE_COLOUR = "#000000"
PALETTE = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")
TRAJECTORY_COLOURS = {"periodic": "#1f77b4", "aperiodic": "#d62728", "pick_and_place": "#2ca02c"}
_FALLBACK = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
# Centres of the paper's partial enlargements [s], per joint (Figs. 9b, 10b).
ZOOM_CENTRE = (6.59, 4.92)
# Half-widths of the enlargements [s]: position errors are ~1e-4 of the motion, so narrow.
ZOOM_HALF_WIDTH = {"position": 0.002, "velocity": 0.1}
# Paper figure numbers: (kind, trajectory) -> numbers for joint 1 and joint 2.
FIGURE_NUMBERS = {
    ("position", "periodic"): (9, 10), ("velocity", "periodic"): (11, 12),
    ("position", "aperiodic"): (13, 14), ("velocity", "aperiodic"): (15, 16),
}
EFFORT_AVERAGE_S = 0.01  # moving average of the effort figure [s]
TRAJECTORY_NAMES = {"periodic": "periodic", "aperiodic": "aperiodic", "pick_and_place": "pick and place"}


@dataclass
class Run:
    """One recorded run with the label it has in legends."""

    result: RunResult
    label: str
    bag: Path
    law: str = ""  # the law's own label (the start of ``label``)

    @property
    def controller(self) -> str:
        """The run's controller type."""
        return self.result.controller

    @property
    def trajectory(self) -> str:
        """The run's reference trajectory."""
        return self.result.trajectory


def colour(controller: str) -> str:
    """The controller's colour: by its place among the installed laws (a stable hash if not installed)."""
    installed = registry.controller_types()
    if controller in installed:
        return PALETTE[installed.index(controller) % len(PALETTE)]
    return _FALLBACK[sum(map(ord, controller)) % len(_FALLBACK)]


# With the colour, a line style and a marker per law, in the same order: curves that lie
# within a line's width of each other (the sliding-mode laws in an enlargement) stay apart.
LINE_STYLES = (("-", None), ("-.", "v"), ("--", "s"), (":", "o"), ("-", "^"), ("-.", "D"), ("--", "x"),
               (":", "P"), ("-", "*"), ("-.", "h"))
MARKERS_PER_PANEL = 9  # markers along a curve in each panel, shifted per curve so they never coincide


def line_style(controller: str) -> dict[str, Any]:
    """The controller's line style and marker (matplotlib keywords), by its place among the installed laws."""
    installed = registry.controller_types()
    i = installed.index(controller) if controller in installed else sum(map(ord, controller))
    ls, marker = LINE_STYLES[i % len(LINE_STYLES)]
    return {"ls": ls, "marker": marker, "ms": 5, "mfc": "none"} if marker else {"ls": ls}


def _order(run: Run) -> tuple[int, str]:
    c = run.controller
    return (registry.rank(c), run.label)


def finite(y: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """``y`` with every value that is not finite replaced by NaN (a gap in the curve)."""
    y = np.asarray(y, dtype=float)
    return np.where(np.isfinite(y), y, np.nan)


def _limits(y: np.ndarray[Any, Any]) -> tuple[float, float] | None:
    good = y[np.isfinite(y)]
    return (float(good.min()), float(good.max())) if good.size else None


def label_runs(results: Sequence[tuple[RunResult, Path]],
               statuses: dict[Path, RunStatus] | None = None) -> list[Run]:
    """Legend labels: the paper's controller names; the bag's parent when one repeats;
    the status of a run that did not complete. With ``statuses`` (recorded runs) a law's
    label is the one its bag recorded (:func:`registry.recorded_label`), never that of what
    is installed now; without, the installed law's."""
    counts: dict[tuple[str, str], int] = {}
    for result, _ in results:
        key = (result.controller, result.trajectory)
        counts[key] = counts.get(key, 0) + 1
    runs = []
    for result, bag in results:
        status = (statuses or {}).get(bag)
        if statuses is None:
            law = registry.label(result.controller)
        else:
            law = registry.recorded_label(result.controller, status.law_label if status is not None else "")
        label = law
        if counts[(result.controller, result.trajectory)] > 1:
            label += f" ({bag.parent.name}/{bag.name})"
        if status is not None and not status.complete:
            label += f" ({status.describe()})"
        runs.append(Run(result, label, bag, law))
    return sorted(runs, key=_order)


def _save(fig: Figure, out: Path, stem: str, pdf: bool) -> list[Path]:
    paths = [out / f"{stem}.png"]
    fig.savefig(paths[0], dpi=130)
    if pdf:
        paths.append(out / f"{stem}.pdf")
        fig.savefig(paths[1])
    plt.close(fig)
    return paths


def _stem(kind: str, trajectory: str, joint: int | None = None) -> str:
    numbers = FIGURE_NUMBERS.get((kind, trajectory))
    name = f"{kind}-joint{joint + 1}-{trajectory}" if joint is not None else f"{kind}-{trajectory}"
    return f"fig{numbers[joint]:02d}-{name}" if numbers and joint is not None and joint < len(numbers) else name


def _title(trajectory: str) -> str:
    return TRAJECTORY_NAMES.get(trajectory, trajectory)


def _fig_label(kind: str, trajectory: str, joint: int) -> str:
    numbers = FIGURE_NUMBERS.get((kind, trajectory))
    return f"(cf. paper Fig. {numbers[joint]}) " if numbers and joint < len(numbers) else ""


def joints_of(runs: Sequence[Run]) -> int:
    """The joints the runs share (a figure of several arms draws the joints they all have)."""
    return min((r.result["position"].shape[1] for r in runs), default=2)


def plot_reference(runs: Sequence[Run], out: Path, pdf: bool = False) -> list[Path]:
    """Fig. 8: qd and qd' per joint, one figure per trajectory (the first bag of each)."""
    paths: list[Path] = []
    seen: set[str] = set()
    for run in runs:
        if run.trajectory in seen:
            continue
        seen.add(run.trajectory)
        r = run.result
        joints = joints_of([run])
        fig, grid = plt.subplots(joints, 1, figsize=(8, 3 * joints), sharex=True, squeeze=False,
                                 layout="constrained")
        axes = grid[:, 0]
        for joint, ax in enumerate(axes):
            ax.plot(r.time, finite(r["reference_position"][:, joint]), color="#1f77b4", label="position $q_d$ [rad]")
            ax.plot(r.time, finite(r["reference_velocity"][:, joint]), color="#d62728", ls="--",
                    label="velocity $\\dot q_d$ [rad/s]")
            ax.set_ylabel(f"joint {joint + 1}\n[rad], [rad/s]")
            ax.set_title(f"({chr(ord('a') + joint)}) joint {joint + 1}", loc="left", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("time t [s]")
        number = "Fig. 8 " if run.trajectory in ("periodic", "aperiodic") and joints == 2 else ""
        fig.suptitle(f"{number}reference trajectory: {_title(run.trajectory)}")
        paths += _save(fig, out, f"fig08-reference-{run.trajectory}"
                       if number else f"reference-{run.trajectory}", pdf)
    return paths


def _window(time: np.ndarray[Any, Any], centre: float, half: float) -> tuple[float, float]:
    """The zoom window [s]: around ``centre``, or the run's middle when it is shorter."""
    end = float(time[-1]) if len(time) else 0.0
    if centre + half > end:
        centre = 0.5 * end
        half = min(half, 0.5 * end) if end > 0 else half
    return centre - half, centre + half


def zoom_title(window: tuple[float, float], paper_centre: float, end: float) -> str:
    """Panel (b)'s title; it says so when the run ends before the paper's instant and the
    enlargement moved to the run's middle."""
    centre = 0.5 * (window[0] + window[1])
    title = f"(b) partial enlargement near t = {centre:.2f} s"
    if abs(centre - paper_centre) > 1e-9:
        title += f" (the run ends at {end:g} s, before the paper's t = {paper_centre:g} s: moved to its middle)"
    return title


Curve = tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], dict[str, Any], bool]


def _spread_markers(style: dict[str, Any], samples: int, index: int, count: int) -> dict[str, Any]:
    """``style`` with its markers every samples/MARKERS_PER_PANEL samples, the i-th of ``count``
    curves shifted by i/count of that spacing (markers of overlapping curves never coincide)."""
    if style.get("marker") is None:
        return style
    every = max(1, samples // MARKERS_PER_PANEL)
    return {**style, "markevery": (int(every * index / count), every)}


def _enlargement(ax: Axes, full: Axes, curves: Sequence[Curve], window: tuple[float, float]) -> None:
    """Panel ``ax``: ``curves`` (t, y, style, fits) over ``window``, y-limits fitting the
    curves with ``fits``; the window is marked on ``full``."""
    lo, hi = np.inf, -np.inf
    clipped = []
    for i, (t, y, style, fits) in enumerate(curves):
        mask = (t >= window[0]) & (t <= window[1])
        if not mask.any():
            continue
        ax.plot(t[mask], y[mask], **_spread_markers(style, int(mask.sum()), i, len(curves)))
        span = _limits(y[mask])
        if span is None:
            continue
        if fits:
            lo, hi = min(lo, span[0]), max(hi, span[1])
        else:
            clipped.append((style.get("label", ""), span))
    ax.set_xlim(*window)
    if np.isfinite(lo) and np.isfinite(hi):
        pad = 0.1 * (hi - lo) if hi > lo else max(abs(hi), 1e-9) * 1e-3
        ax.set_ylim(lo - pad, hi + pad)
        off = [name for name, (ymin, ymax) in clipped if ymax < lo - pad or ymin > hi + pad]
        if off:
            ax.text(0.01, 0.97, f"off scale here: {', '.join(off)}", transform=ax.transAxes, fontsize=8,
                    va="top", color="0.3")
    ax.grid(alpha=0.3)
    full.axvspan(*window, color="0.6", alpha=0.35, lw=0)
    full.annotate("(b)", xy=(window[1], 0.02), xycoords=("data", "axes fraction"), fontsize=8, color="0.3")


def plot_tracking(kind: str, trajectory: str, runs: Sequence[Run], joint: int, out: Path, *,
                  pdf: bool = False) -> list[Path]:
    """Position or (low-passed) velocity tracking of one joint: (a) the run, (b) the
    partial enlargement near the paper's instant; the legend beside the axes.

    The measured velocity is drawn low-passed (tau = 0.2 s, :func:`~arm_controller.analysis.metrics.lowpass`,
    as the velocity RMSE takes it), so the velocity figures draw the reference both ways:
    qd' itself (what the RMSE compares with, dashed) and qd' through the same filter (what
    a perfect tracker's low-passed velocity is, solid grey); a law that lags only by the
    filter lies on the second.
    """
    if not runs:
        return []
    fig, (ax, zoom) = plt.subplots(2, 1, figsize=(11, 7.5), layout="constrained", height_ratios=(1.0, 0.9))
    ref_name = "reference_position" if kind == "position" else "reference_velocity"
    first = runs[0].result
    reference = finite(first[ref_name][:, joint])
    raw = {"color": REFERENCE_COLOUR, "ls": "--", "lw": 1.2, "zorder": 5}
    if kind == "position":
        curves: list[Curve] = [(first.time, reference, {**raw, "label": "reference $q_d$"}, True)]
    else:
        curves = [(first.time, reference, {**raw, "label": "reference $\\dot q_d$\n(the RMSE compares with it)"}, True)]
        if first.dt > 0:
            with np.errstate(all="ignore"):
                filtered = finite(lowpass(first[ref_name], first.dt)[:, joint])
            label = "reference $\\dot q_d$ low-passed\nlike the measured velocity\n(a perfect tracker's curve)"
            style = {"color": "0.55", "lw": 2.4, "alpha": 0.8, "zorder": 1, "label": label}
            curves.append((first.time, filtered, style, True))
    others = any(r.controller != "pid" for r in runs)
    for run in runs:
        r = run.result
        if kind == "position":
            y = finite(r["position"][:, joint])
        else:
            with np.errstate(all="ignore"):
                y = finite(lowpass(r["velocity"], r.dt)[:, joint]) if r.dt > 0 else finite(r["velocity"][:, joint])
        style = {"color": colour(run.controller), "lw": 1.1, "label": run.label, **line_style(run.controller)}
        # The enlargement fits the controllers near the reference; PID (errors 100x larger) may leave it.
        curves.append((r.time, y, style, not (others and run.controller == "pid")))
    for i, (t, y, style, _) in enumerate(curves):
        ax.plot(t, y, **_spread_markers(style, len(t), i, len(curves)))
    unit = "rad" if kind == "position" else "rad/s"
    what = f"position q{joint + 1}" if kind == "position" else "velocity, low-passed (tau = 0.2 s)"
    for a in (ax, zoom):
        a.set_xlabel("time t [s]")
        a.set_ylabel(f"joint {joint + 1} {what} [{unit}]")
    ax.set_xlim(float(first.time[0]), float(first.time[-1]))
    ax.grid(alpha=0.3)
    centre = ZOOM_CENTRE[joint % len(ZOOM_CENTRE)]  # a joint beyond the paper's two: its paper joint's (j mod 2)
    window = _window(first.time, centre, ZOOM_HALF_WIDTH[kind])
    _enlargement(zoom, ax, curves, window)
    # Outside the axes: over the curves, a legend hides what the figure is for.
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8)
    ax.set_title("(a)", loc="left", fontsize=10)
    zoom.set_title(zoom_title(window, centre, float(first.time[-1])), loc="left", fontsize=10)
    fig.suptitle(f"{_fig_label(kind, trajectory, joint)}{kind} tracking of joint {joint + 1}, "
                 f"{_title(trajectory)} trajectory")
    return _save(fig, out, _stem(kind, trajectory, joint), pdf)


def _grid(runs: Sequence[Run]) -> tuple[Figure, np.ndarray[Any, Any]]:
    """One row per run, one column per joint."""
    joints = joints_of(runs)
    fig, axes = plt.subplots(len(runs), joints, figsize=(5 * joints, 1.9 * len(runs) + 1.0), sharex=True,
                             squeeze=False, layout="constrained")
    return fig, axes


def plot_error(trajectory: str, runs: Sequence[Run], out: Path, pdf: bool = False) -> list[Path]:
    """Position error e = q - qd per controller (rows) and joint (columns), own scales."""
    if not runs:
        return []
    fig, axes = _grid(runs)
    for row, run in enumerate(runs):
        r = run.result
        with np.errstate(all="ignore"):
            e = r["position"] - r["reference_position"]
        for joint in range(axes.shape[1]):
            ax = axes[row, joint]
            ax.plot(r.time, finite(e[:, joint]), color=colour(run.controller), lw=0.7, rasterized=True)
            ax.axhline(0.0, color="0.5", lw=0.6)
            with np.errstate(all="ignore"):
                rms = float(np.sqrt(np.mean(e[:, joint] ** 2)))
            text = f"{rms:.3g} rad" if np.isfinite(rms) else "not finite"
            ax.set_title(f"{run.label}, joint {joint + 1}: RMSE {text}", fontsize=9, loc="left")
            ax.set_ylabel("e [rad]")
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
            ax.grid(alpha=0.3)
    for joint in range(axes.shape[1]):
        axes[-1, joint].set_xlabel("time t [s]")
    fig.suptitle(f"position tracking error e = q - q_d, {_title(trajectory)} trajectory")
    return _save(fig, out, f"error-{trajectory}", pdf)


def moving_average(x: np.ndarray[Any, Any], n: int) -> np.ndarray[Any, Any]:
    """Centred moving average over ``n`` samples (shorter at the ends; at most the whole run)."""
    n = min(n, len(x))
    if n <= 1:
        return x
    kernel = np.ones(n)
    return np.convolve(x, kernel, "same") / np.convolve(np.ones(len(x)), kernel, "same")


def plot_effort(trajectory: str, runs: Sequence[Run], out: Path, pdf: bool = False) -> list[Path]:
    """Commanded torque U per controller and joint: every sample (the band is the
    switching chatter) and its 10 ms moving average."""
    if not runs:
        return []
    fig, axes = _grid(runs)
    for row, run in enumerate(runs):
        r = run.result
        n = max(1, round(EFFORT_AVERAGE_S / r.dt)) if r.dt > 0 else 1
        for joint in range(axes.shape[1]):
            ax = axes[row, joint]
            u = finite(r["effort"][:, joint])
            ax.plot(r.time, u, color=colour(run.controller), lw=0.5, alpha=0.35, label="U, every sample",
                    rasterized=True)
            ax.plot(r.time, moving_average(u, n), color=colour(run.controller), lw=1.2,
                    label=f"U, {EFFORT_AVERAGE_S * 1e3:g} ms moving average")
            ax.set_title(f"{run.label}, joint {joint + 1}", fontsize=9, loc="left")
            ax.set_ylabel("torque U [N m]")
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(loc="upper right", fontsize=7)
    for joint in range(axes.shape[1]):
        axes[-1, joint].set_xlabel("time t [s]")
    fig.suptitle(f"commanded torque U (before backlash), {_title(trajectory)} trajectory")
    return _save(fig, out, f"effort-{trajectory}", pdf)


def plot_weights(runs: Sequence[Run], out: Path, pdf: bool = False) -> list[Path]:
    """Fig. 17: ||W_hat|| over time of every run whose law records weights, per trajectory.

    The runs are picked by what they recorded (:attr:`RunResult.records_weights`), not by
    the law's name, so any plugin with adaptive weights is drawn; with several such laws
    each line also names its law.
    """
    order = list(TRAJECTORY_COLOURS)
    nn = sorted((r for r in runs if r.result.records_weights),
                key=lambda r: order.index(r.trajectory) if r.trajectory in order else len(order))
    if not nn:
        return []
    laws = list(dict.fromkeys(r.controller for r in nn))
    several = len(laws) > 1
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    for i, run in enumerate(nn):
        r = run.result
        tcol = TRAJECTORY_COLOURS.get(run.trajectory, _FALLBACK[i % len(_FALLBACK)])
        law = run.law or registry.label(run.controller)
        label = _title(run.trajectory) + (run.label[len(law):] if "(" in run.label else "")
        style = ("-", "--", ":", "-.")[laws.index(run.controller) % 4]
        if several:
            label = f"{law}, {label}"
        norm = finite(r.nn_weight_norm)
        axes[0].plot(r.time, norm, color=tcol, ls=style, lw=1.0, label=label)
        with np.errstate(invalid="ignore"):
            positive = np.where(norm > 0, norm, np.nan)
        axes[1].semilogy(r.time, positive, color=tcol, ls=style, lw=1.0, label=label)
    axes[0].set_title("(a) weight norm", loc="left", fontsize=10)
    axes[1].set_title("(b) the same, logarithmic", loc="left", fontsize=10)
    for ax in axes:
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("||W_hat|| (Frobenius) [rad/s^2]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 17 ARBNN weight evolution of the proposed controller")
    return _save(fig, out, "fig17-nn-weights", pdf)


def make_figures(runs: Sequence[Run], out: Path, pdf: bool = False) -> list[Path]:
    """Every figure the runs allow; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = plot_reference(runs, out, pdf)
    trajectories = list(dict.fromkeys(r.trajectory for r in runs))
    for trajectory in trajectories:
        group = [r for r in runs if r.trajectory == trajectory]
        for kind in ("position", "velocity"):
            for joint in range(joints_of(group)):
                paths += plot_tracking(kind, trajectory, group, joint, out, pdf=pdf)
        paths += plot_error(trajectory, group, out, pdf)
        paths += plot_effort(trajectory, group, out, pdf)
    paths += plot_weights(runs, out, pdf)
    return paths
