"""The study's figures: the paper's figures from the seed-0 runs, and the study's own.

- the paper's Figs. 8-17 (:func:`arm_controller.analysis.plots.make_figures`) from the in-process
  runs of the first seed;
- ``study-montecarlo-<trajectory>``: every seed's RMSE per cell and controller, the mean
  with its 95 % t-interval, and the paper's value;
- ``study-ablations-<trajectory>``: the proposed controller's ablations (terms, gain
  sweep, TDE delay, payload scale);
- ``study-pick-and-place``: the pick-and-place reference and |e| of every controller.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from arm_controller.analysis.paper import paper_rmse
from arm_controller.analysis.plots import colour, label_runs, make_figures
from arm_controller.controllers.registry import label as law_label
from arm_controller.controllers.registry import rank as law_rank
from arm_controller.result import RunResult
from arm_controller.study.plan import GAIN_SCALES, PAPER_TRAJECTORIES, PAYLOAD_SCALES, PICK, TDE_DELAYS
from arm_controller.study.results import CELLS, MC, Runs, cell_name, unit_of

DPI = 130


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _kept(runs: Runs, group: str) -> list[tuple[RunResult, Path]]:
    out = []
    for r in runs.all:
        if r.task.group == group and r.result is not None:
            out.append((r.result, Path("inprocess") / f"seed{r.task.seed}"))
    return out


def montecarlo_figure(runs: Runs, trajectory: str, out: Path) -> Path:
    """Per-seed RMSE of each controller on ``trajectory``, with the paper's values."""
    unit = unit_of(trajectory)
    fig, axes = plt.subplots(1, 4, figsize=(14, 4.2), layout="constrained")
    rng = np.random.default_rng(0)  # jitter only
    for ax, (metric, joint) in zip(axes, CELLS, strict=True):
        star: str | None = "paper"  # the legend's entry, on the first star drawn
        for i, ctrl in enumerate(runs.controllers()):
            values = np.array(runs.values((*MC, ctrl), trajectory, metric, joint)) / unit
            if values.size == 0:
                continue
            iv = runs.interval((*MC, ctrl), trajectory, metric, joint)
            assert iv is not None
            x = i + rng.uniform(-0.12, 0.12, values.size)
            ax.scatter(x, values, s=10, color=colour(ctrl), alpha=0.5, lw=0)
            ax.errorbar(i + 0.3, iv.mean / unit, yerr=[[(iv.mean - iv.low) / unit], [(iv.high - iv.mean) / unit]],
                        fmt="o", color=colour(ctrl), ms=4, capsize=3)
            paper = paper_rmse(trajectory, ctrl)
            if paper:
                ax.scatter([i], [paper[metric][joint] / unit], marker="*", s=120, color="k", zorder=5, label=star)
                star = None
        ax.set_xticks(range(len(runs.controllers())), [law_label(c) for c in runs.controllers()], rotation=20)
        if metric == "position":
            ax.set_yscale("log")
        ax.set_ylabel(f"RMSE [{unit:g} {'rad' if metric == 'position' else 'rad/s'}]")
        ax.set_title(cell_name(metric, joint), fontsize=10)
        ax.grid(alpha=0.3, which="both", axis="y")
    if axes[0].get_legend_handles_labels()[0]:  # no star when no law of the paper ran
        axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(f"{trajectory} trajectory: RMSE of every seed (dots), mean and 95 % t-interval (bars), "
                 "the paper's value (star)")
    return _save(fig, out / f"study-montecarlo-{trajectory}.png")


def _series(runs: Runs, variants: Sequence[tuple[str, str]], controller: str, trajectory: str,
            joint: int) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    unit = unit_of(trajectory)
    mean, low, high = [], [], []
    for v in variants:
        iv = runs.interval((*v, controller), trajectory, "position", joint)
        mean.append(iv.mean / unit if iv else np.nan)
        low.append(iv.low / unit if iv else np.nan)
        high.append(iv.high / unit if iv else np.nan)
    return np.array(mean), np.array(low), np.array(high)


def _sweep(ax: Any, runs: Runs, xs: Sequence[float], variants: Sequence[tuple[str, str]], *,
           controllers: Sequence[str], trajectory: str) -> None:
    drawn = False
    for ctrl in controllers:
        for joint, style in ((0, "-o"), (1, "--s")):
            m, lo, hi = _series(runs, variants, ctrl, trajectory, joint)
            ax.plot(xs, m, style, color=colour(ctrl), ms=4, label=f"{law_label(ctrl)} J{joint + 1}")
            ax.fill_between(xs, lo, hi, color=colour(ctrl), alpha=0.15, lw=0)
            drawn = drawn or bool(np.any(np.isfinite(m) & (m > 0)))
    if not drawn:  # no run of the panel succeeded (or none was run): nothing to scale
        ax.text(0.5, 0.5, "no runs", transform=ax.transAxes, ha="center")
        ax.set_xlim(min(xs), max(xs))  # no data limits: the caller's log x-scale needs these
        return
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)


def ablation_figure(runs: Runs, trajectory: str, out: Path) -> Path:
    """RMSE of the ablations (NN off, varpi, gains, delay, payload) on ``trajectory``."""
    unit = unit_of(trajectory)
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.2), layout="constrained")
    # (a) terms of the law
    ax = axes[0]
    bars = [("Proposed", MC, "nftsmc_arbnn"), ("NN off", ("ablation", "nn_off"), "nftsmc_arbnn"),
            ("varpi = 0", ("ablation", "varpi_0"), "nftsmc_arbnn"), ("NFTSMC+TDE", MC, "nftsmc_tde")]
    width = 0.38
    for joint in (0, 1):
        label: str | None = f"J{joint + 1}"  # on the first bar drawn (a law may not have run)
        for i, (_, variant, ctrl) in enumerate(bars):
            iv = runs.interval((*variant, ctrl), trajectory, "position", joint)
            if iv is None:
                continue
            ax.bar(i + (joint - 0.5) * width, iv.mean / unit, width, color=colour(ctrl),
                   alpha=1.0 if joint == 0 else 0.55, capsize=3,
                   yerr=[[(iv.mean - iv.low) / unit], [(iv.high - iv.mean) / unit]],
                   label=label, edgecolor="k", lw=0.5)
            label = None
    ax.set_xticks(range(len(bars)), [b[0] for b in bars], rotation=15)
    ax.set_ylabel(f"position RMSE [{unit:g} rad]")
    ax.set_title("(a) terms of the law (left J1, right J2)", fontsize=10, loc="left")
    ax.grid(alpha=0.3, axis="y")
    # (b) gains
    gains = [MC if s == 1.0 else ("ablation", f"gain_x{s:g}") for s in GAIN_SCALES]
    _sweep(axes[1], runs, GAIN_SCALES, gains, controllers=("nftsmc_arbnn",), trajectory=trajectory)
    axes[1].set_xscale("log", base=2)
    axes[1].set_xticks(GAIN_SCALES, [f"{g:g}" for g in GAIN_SCALES])
    axes[1].set_xlabel("switching gains (delta, rho, varphi) x scale")
    axes[1].set_title("(b) switching gain sweep", fontsize=10, loc="left")
    # (c) delay
    delays = [MC if d == 1 else ("ablation", f"delay_{d}") for d in TDE_DELAYS]
    _sweep(axes[2], runs, TDE_DELAYS, delays, controllers=("nftsmc_tde", "nftsmc_arbnn"), trajectory=trajectory)
    axes[2].set_xscale("log")
    axes[2].set_xticks(TDE_DELAYS, [str(d) for d in TDE_DELAYS])
    axes[2].set_xlabel("TDE delay L [samples of 0.1 ms]")
    axes[2].set_title("(c) TDE delay", fontsize=10, loc="left")
    # (d) payload
    payloads = [MC if s == 1.0 else ("ablation", f"payload_x{s:g}") for s in PAYLOAD_SCALES]
    _sweep(axes[3], runs, PAYLOAD_SCALES, payloads, controllers=("nftsmc_tde", "nftsmc_arbnn"),
           trajectory=trajectory)
    axes[3].set_xlabel("payload scale")
    axes[3].set_title("(d) payload scale", fontsize=10, loc="left")
    for ax in axes[1:]:
        ax.set_ylabel(f"position RMSE [{unit:g} rad]")
    for i, (_, variant, ctrl) in enumerate(bars):
        if runs.interval((*variant, ctrl), trajectory, "position", 0) is None:  # not run (--controllers) or failed
            axes[0].text(i, 0.02, "no runs", transform=axes[0].get_xaxis_transform(), ha="center", fontsize=8)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle(f"ablations, {trajectory} trajectory: mean position RMSE and 95 % t-interval over the seeds")
    return _save(fig, out / f"study-ablations-{trajectory}.png")


def pick_and_place_figure(runs: Runs, out: Path) -> Path | None:
    """Tracking error of each controller on the pick-and-place run (None without runs)."""
    kept = {r.task.controller: r.result for r in runs.all
            if r.task.group == "pick_and_place" and r.result is not None}
    if not kept:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, layout="constrained")
    first = next(iter(kept.values()))
    assert first is not None
    for joint, style in ((0, "-"), (1, "--")):
        axes[0].plot(first.time, first["reference_position"][:, joint], style, color="k", label=f"q_d{joint + 1}")
    axes[0].set_ylabel("reference [rad]")
    axes[0].legend(fontsize=8)
    for joint in (0, 1):
        ax = axes[joint + 1]
        for ctrl in sorted(kept, key=lambda c: (law_rank(c), c)):
            r = kept.get(ctrl)
            if r is None:
                continue
            e = np.abs(r["position"][:, joint] - r["reference_position"][:, joint])
            ax.semilogy(r.time, np.maximum(e, 1e-8), color=colour(ctrl), lw=0.8, label=law_label(ctrl), rasterized=True)
        ax.set_ylabel(f"|e{joint + 1}| [rad]")
        ax.set_ylim(bottom=1e-7)  # the zero crossings of e dip further; they carry no information
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, ncols=4, loc="lower right")
    for ax in axes:
        ax.axvspan(PICK.grasp, PICK.release, color="0.85", alpha=0.5, lw=0)
        for t in (PICK.grasp, PICK.release):
            ax.axvline(t, color="0.4", lw=0.8, ls=":")
        ax.set_xlim(float(first.time[0]), float(first.time[-1]))
    for t, name in ((PICK.grasp, "grasp"), (PICK.release, "release")):
        if t < float(first.time[-1]):  # a label outside the axes would squeeze the layout
            axes[0].text(t, 0.02, f" {name}", transform=axes[0].get_xaxis_transform(), fontsize=8)
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle("pick and place (seed 0): reference and tracking error; shaded: payload held")
    return _save(fig, out / "study-pick-and-place.png")


def write_figures(runs: Runs, out: Path, paper_figures: bool = True) -> list[Path]:
    """The study's figures, and the paper's (from the first seed) unless ``paper_figures`` is false."""
    out.mkdir(parents=True, exist_ok=True)
    paths = make_figures(label_runs(_kept(runs, "mc")), out) if paper_figures else []
    for trajectory in PAPER_TRAJECTORIES:
        paths.append(montecarlo_figure(runs, trajectory, out))
        paths.append(ablation_figure(runs, trajectory, out))
    pnp = pick_and_place_figure(runs, out)
    if pnp is not None:
        paths.append(pnp)
    return paths
