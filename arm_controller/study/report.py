"""The study's analysis and its report: the text of ``results.md``.

Everything here is computed from the runs of the plan (:mod:`arm_controller.study.plan`),
as :mod:`arm_controller.study.results` holds them; nothing is
typed in by hand except the paper's values (``arm_controller.analysis.paper``) and the wording of
its claims (:data:`CLAIMS`), each checked against the runs.

Intervals are 95 % Student-t intervals of the mean over the seeds; comparisons between
two controllers are paired by seed (the same disturbance sequence for both), as a
Student-t interval of the mean paired difference.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from itertools import combinations
from pathlib import Path

from arm_controller.analysis.paper import PAPER_CONTROLLERS, TABLE_NUMBERS, paper_rmse
from arm_controller.analysis.stats import Interval, Paired, mean_interval, paired
from arm_controller.controllers.registry import label as law_label
from arm_controller.study.plan import (
    GAIN_SCALES,
    PAPER_TRAJECTORIES,
    PAYLOAD_SCALES,
    PICK,
    TDE_DELAYS,
    TRANSIENT_WINDOW,
    Settings,
)
from arm_controller.study.results import CELLS, MC, GraphCheck, Key, Runs, TaskResult, cell_name, unit_of

METRICS = ("position", "velocity")
UNIT_NAMES = {"position": "rad", "velocity": "rad/s"}


def fmt(x: float) -> str:
    """About three significant digits, never in exponent form for table-sized numbers."""
    if not math.isfinite(x):
        return "n/a"
    a = abs(x)
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a >= 1:
        return f"{x:.2f}"
    if a >= 0.01:
        return f"{x:.3f}"
    return f"{x:.2g}"


def fmt_ratio(r: float) -> str:
    """A ratio; near 1 with enough digits to show the difference."""
    if math.isfinite(r) and abs(r - 1.0) < 0.01:
        return f"{r:.5f}"
    return fmt(r)


def fmt_interval(iv: Interval, unit: float = 1.0) -> str:
    """``mean [low, high]`` of ``iv`` in ``unit``."""
    return f"{fmt(iv.mean / unit)} [{fmt(iv.low / unit)}, {fmt(iv.high / unit)}]"


# ---------------------------------------------------------------- claims


@dataclass(frozen=True)
class Comparison:
    """The claim that controller ``better`` has a lower RMSE than ``worse`` in one cell."""

    better: str
    worse: str
    trajectory: str
    metric: str
    joint: int


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: where it is, its text, and the comparisons that test it."""

    where: str
    text: str
    comparisons: tuple[Comparison, ...]


def _all_better(best: str, trajectory: str, metric: str, joint: int, others: Sequence[str] | None = None
                ) -> tuple[Comparison, ...]:
    rest = others if others is not None else [c for c in PAPER_CONTROLLERS if c != best]
    return tuple(Comparison(best, o, trajectory, metric, joint) for o in rest)


def _all_worse(worst: str, trajectory: str, metric: str, joint: int) -> tuple[Comparison, ...]:
    return tuple(Comparison(o, worst, trajectory, metric, joint) for o in PAPER_CONTROLLERS if o != worst)


CLAIMS = (
    Claim("Sec. 4.2, Fig. 9a", "periodic, joint 1 position: PID clearly underperformed the other controllers",
          _all_worse("pid", "periodic", "position", 0)),
    Claim("Sec. 4.2, Fig. 9b, Table 2",
          "periodic, joint 1 position: the proposed controller clearly outperformed the other controllers",
          _all_better("nftsmc_arbnn", "periodic", "position", 0)),
    Claim("Sec. 4.2, Fig. 10b, Table 2",
          "periodic, joint 2 position: the proposed controller is still relatively the best",
          _all_better("nftsmc_arbnn", "periodic", "position", 1)),
    Claim("Sec. 4.2, Figs. 11-12",
          "periodic, joint 1 velocity: the proposed controller outperformed the other controllers",
          _all_better("nftsmc_arbnn", "periodic", "velocity", 0)),
    Claim("Sec. 4.2, Fig. 13",
          "aperiodic, joint 1 position: PID performs relatively worst and the proposed controller the best",
          _all_worse("pid", "aperiodic", "position", 0) + _all_better("nftsmc_arbnn", "aperiodic", "position", 0,
                                                                     ["nftsmc", "nftsmc_tde"])),
    Claim("Sec. 4.2, Fig. 14", "aperiodic, joint 2 position: the proposed controller is also the best",
          _all_better("nftsmc_arbnn", "aperiodic", "position", 1)),
    Claim("Sec. 4.2, Figs. 15-16",
          "aperiodic velocity: NFTSMC performs best, better than the proposed controller and NFTSMC+TDE",
          tuple(Comparison("nftsmc", o, "aperiodic", "velocity", j) for j in (0, 1)
                for o in ("nftsmc_arbnn", "nftsmc_tde"))),
    Claim("Sec. 4.2, Figs. 15b-16b",
          "aperiodic velocity: of the two with TDE, the proposed controller is better than NFTSMC+TDE",
          tuple(Comparison("nftsmc_arbnn", "nftsmc_tde", "aperiodic", "velocity", j) for j in (0, 1))),
)


def comparison_outcome(runs: Runs, c: Comparison) -> tuple[str, Paired | None]:
    """'holds', 'holds (n.s.)', 'reversed (n.s.)' or 'reversed' for one comparison."""
    p = runs.mc_paired(c.better, c.worse, c.trajectory, c.metric, c.joint)
    if p is None:
        return "not run", None
    d = p.difference
    if d.mean < 0:
        return ("holds" if d.high < 0 else "holds (n.s.)"), p
    return ("reversed" if d.low > 0 else "reversed (n.s.)"), p


def claim_verdict(runs: Runs, claim: Claim) -> tuple[str, list[str]]:
    """Verdict and the evidence, one line per comparison."""
    outcomes = []
    lines = []
    for c in claim.comparisons:
        outcome, p = comparison_outcome(runs, c)
        outcomes.append(outcome)
        if p is not None:
            lines.append(
                f"{law_label(c.better)} vs {law_label(c.worse)} ({c.trajectory}, {cell_name(c.metric, c.joint)}): "
                f"ratio of means {fmt_ratio(p.ratio)}, lower in {p.a_smaller}/{p.n} seeds: {outcome}"
            )
    if "not run" in outcomes:  # a law of the claim was left out (arm-study --controllers)
        missing = dict.fromkeys(law for c in claim.comparisons for law in (c.better, c.worse)
                                if not runs.get((*MC, law), c.trajectory))
        verdict = (f"**not tested**: {', '.join(law_label(m) for m in missing)} not run" if missing
                   else "**not tested**: no successful runs to compare")
    elif all(o == "holds" for o in outcomes):
        verdict = "**holds**"
    elif all(o.startswith("holds") for o in outcomes):
        verdict = "**holds by the means**, not significantly in every comparison"
    elif any(o == "reversed" for o in outcomes):
        verdict = "**does not hold**"
    else:
        verdict = "**not shown**: some comparisons are reversed, within the seed-to-seed noise"
    return verdict, lines


# ---------------------------------------------------------------- markdown sections


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(row) + " |" for row in rows]
    return [*out, ""]


def section_tables(runs: Runs, settings: Settings) -> list[str]:
    """Section 1: Tables 2 and 3 over the seeds, beside the paper's values."""
    lines = ["## 1. Tables 2 and 3 over the seeds", ""]
    lines.append(
        f"Mean [95 % t-interval of the mean] over {settings.seeds} seeds, in the paper's units; `paper` is the "
        "paper's single value, `ratio` = our mean / paper, `in range` says whether the paper's value lies within "
        "the range (min-max) of our single runs."
    )
    lines.append("")
    for trajectory in PAPER_TRAJECTORIES:
        unit = unit_of(trajectory)
        lines.append(f"### Table {TABLE_NUMBERS[trajectory]}: {trajectory} trajectory "
                     f"(position in {unit:g} rad, velocity in {unit:g} rad/s)")
        lines.append("")
        header = ["controller"] + [f"{cell_name(m, j)}" for m, j in CELLS]
        rows = []
        for ctrl in runs.controllers():
            paper = paper_rmse(trajectory, ctrl)
            row = [law_label(ctrl)]
            for metric, joint in CELLS:
                iv = runs.interval((*MC, ctrl), trajectory, metric, joint)
                if iv is None:
                    row.append("n/a")
                    continue
                text = fmt_interval(iv, unit)
                if paper:
                    p = paper[metric][joint]
                    inside = "yes" if iv.minimum <= p <= iv.maximum else "no"
                    text += f"<br>paper {fmt(p / unit)}, ratio {fmt(iv.mean / p)}, in range: {inside}"
                row.append(text)
            rows.append(row)
        lines += _table(header, rows)
        spread = []
        for ctrl in runs.controllers():
            for metric, joint in CELLS:
                iv = runs.interval((*MC, ctrl), trajectory, metric, joint)
                if iv is not None and iv.mean > 0:
                    spread.append(iv.sd / iv.mean)
        if spread:
            lines.append(f"Seed-to-seed spread (sd / mean) of the {trajectory} cells: median "
                         f"{fmt(100 * _median(spread))} %, largest {fmt(100 * max(spread))} %.")
            lines.append("")
    return lines


def _median(values: Sequence[float]) -> float:
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def ranking(runs: Runs, trajectory: str, metric: str, joint: int) -> list[str]:
    """The controllers of the Monte Carlo group, best (lowest mean RMSE) first."""
    means = {}
    for c in runs.controllers():
        iv = runs.interval((*MC, c), trajectory, metric, joint)
        if iv is not None:
            means[c] = iv.mean
    return sorted(means, key=means.__getitem__)


def paper_ranking(trajectory: str, metric: str, joint: int) -> list[str]:
    """The paper's laws ranked by its table, best first."""
    values = {c: paper_rmse(trajectory, c) for c in PAPER_CONTROLLERS}
    return sorted((c for c in values if values[c]), key=lambda c: values[c][metric][joint])  # type: ignore[index]


def section_ranking(runs: Runs) -> list[str]:
    """Section 2: our ranking against the paper's, per trajectory and cell."""
    lines = ["## 2. Ranking of the controllers, per trajectory and joint", ""]
    lines.append(
        "Best first. `ours` ranks by the mean over the seeds. `pairs` counts, of the 6 pairwise orderings of the "
        "paper's table, how many our paired comparisons confirm significantly (95 % interval of the paired "
        "difference excludes 0), confirm only by the means, or reverse (significantly or not)."
    )
    lines.append("")
    header = ["trajectory", "cell", "paper's ranking", "our ranking", "same best?", "pairs: confirmed / by means / "
              "reversed n.s. / reversed"]
    rows = []
    for trajectory in PAPER_TRAJECTORIES:
        for metric, joint in CELLS:
            theirs = paper_ranking(trajectory, metric, joint)
            ours = ranking(runs, trajectory, metric, joint)
            counts = {"holds": 0, "holds (n.s.)": 0, "reversed (n.s.)": 0, "reversed": 0}
            for a, b in combinations(theirs, 2):
                outcome, _ = comparison_outcome(runs, Comparison(a, b, trajectory, metric, joint))
                if outcome in counts:
                    counts[outcome] += 1
            same = "yes" if ours and theirs and ours[0] == theirs[0] else "no"
            rows.append([trajectory, cell_name(metric, joint), " < ".join(law_label(c) for c in theirs),
                         " < ".join(law_label(c) for c in ours), same, " / ".join(str(v) for v in counts.values())])
    return lines + _table(header, rows)


def section_claims(runs: Runs) -> tuple[list[str], list[tuple[Claim, str]]]:
    """Section 3: each claim of Sec. 4.2 tested; (lines, verdict per claim)."""
    lines = ["## 3. The paper's claims, checked", ""]
    lines.append(
        "Each claim of the paper's Section 4.2 as comparisons between controllers (paired by seed). `holds`: "
        "every comparison goes the claimed way and significantly; `holds by the means`: the way claimed but not "
        "always significantly; `does not hold`: at least one comparison is significantly the other way; `not "
        "tested`: a law of the claim was not run (`--controllers`)."
    )
    lines.append("")
    verdicts = []
    for i, claim in enumerate(CLAIMS, 1):
        verdict, evidence = claim_verdict(runs, claim)
        verdicts.append((claim, verdict))
        lines.append(f"{i}. *{claim.text}* ({claim.where}): {verdict}.")
        lines += [f"   - {e}" for e in evidence]
    lines.append("")
    return lines, verdicts


def section_arbnn(runs: Runs) -> list[str]:
    """Section 4: what the ARBNN adds (proposed against NN off, paired by seed)."""
    lines = ["## 4. What the ARBNN adds over TDE alone", ""]
    lines.append(
        "Proposed (NFTSMC + TDE + ARBNN, with varpi s) against NFTSMC+TDE, and the proposed controller with its "
        "parts switched off (`NN off`: enable_nn false, varpi s kept; `varpi = 0`: the NN kept). `ratio` = mean "
        "of the first / mean of the second, `lower in` = seeds where the first is lower; `diff` = the 95 % "
        "interval of the mean paired difference, in the table's units."
    )
    lines.append("")
    pairs = (
        ("Proposed vs NFTSMC+TDE", ("mc", "paper", "nftsmc_arbnn"), ("mc", "paper", "nftsmc_tde")),
        ("Proposed vs Proposed with NN off", ("mc", "paper", "nftsmc_arbnn"), ("ablation", "nn_off", "nftsmc_arbnn")),
        ("Proposed vs Proposed with varpi = 0", ("mc", "paper", "nftsmc_arbnn"),
         ("ablation", "varpi_0", "nftsmc_arbnn")),
        ("NN off vs NFTSMC+TDE (the varpi s term alone)", ("ablation", "nn_off", "nftsmc_arbnn"),
         ("mc", "paper", "nftsmc_tde")),
    )
    header = ["comparison", "trajectory", "paper ratio"] + [cell_name(m, j) for m, j in CELLS]
    rows = []
    for name, a, b in pairs:
        for trajectory in PAPER_TRAJECTORIES:
            unit = unit_of(trajectory)
            paper_ratio = "-"
            if a == (*MC, "nftsmc_arbnn") and b == (*MC, "nftsmc_tde"):
                pa, pb = paper_rmse(trajectory, a[2]), paper_rmse(trajectory, b[2])
                if pa and pb:
                    paper_ratio = ", ".join(fmt(pa["position"][j] / pb["position"][j]) for j in (0, 1)) + " (pos.)"
            row = [name, trajectory, paper_ratio]
            for metric, joint in CELLS:
                p = runs.paired(a, b, trajectory, metric, joint)
                if p is None:
                    row.append("n/a")
                    continue
                d = p.difference
                row.append(f"ratio {fmt_ratio(p.ratio)}, lower in {p.a_smaller}/{p.n}<br>diff "
                           f"[{fmt(d.low / unit)}, {fmt(d.high / unit)}]")
            rows.append(row)
    return lines + _table(header, rows)


def _variant_row(runs: Runs, label: str, variant: tuple[str, str], controller: str, *, trajectory: str,
                 baseline: tuple[str, str] | None) -> list[str]:
    unit = unit_of(trajectory)
    row = [label]
    failed = sum(1 for r in runs.get((*variant, controller), trajectory) if r.error)
    for metric, joint in CELLS:
        iv = runs.interval((*variant, controller), trajectory, metric, joint)
        if iv is None:
            row.append("failed" if failed else "n/a")
            continue
        text = fmt_interval(iv, unit)
        if baseline is not None and baseline != variant:
            p = runs.paired((*variant, controller), (*baseline, controller), trajectory, metric, joint)
            if p is not None:
                text += f"<br>x{fmt_ratio(p.ratio)} ({p.a_smaller}/{p.n} lower)"
        row.append(text)
    effort = runs.extra((*variant, controller), trajectory, "effort_rms_1")
    effort2 = runs.extra((*variant, controller), trajectory, "effort_rms_2")
    row.append(f"{fmt(sum(effort) / len(effort))}, {fmt(sum(effort2) / len(effort2))}" if effort else "n/a")
    if failed:
        row[0] += f" ({failed} runs failed)"
    return row


def section_ablations(runs: Runs) -> list[str]:
    """Section 5: the ablations (varpi, gains, TDE delay, payload)."""
    lines = ["## 5. Ablations of the proposed controller", ""]
    lines.append(
        "Mean [95 % t-interval] in the paper's units (Table 2: 1e-4, Table 3: 1e-3); `xR (k/n lower)` = ratio of "
        "means to the baseline of the same controller and how many seeds are lower than it. `effort` = RMS "
        "commanded torque per joint [N m]."
    )
    lines.append("")
    header = ["variant"] + [cell_name(m, j) for m, j in CELLS] + ["effort J1, J2"]
    for trajectory in PAPER_TRAJECTORIES:
        lines.append(f"### {trajectory} trajectory")
        lines.append("")
        lines.append("Terms of the law (proposed controller):")
        lines.append("")
        rows = [
            _variant_row(runs, "baseline (paper's law)", MC, "nftsmc_arbnn", trajectory=trajectory, baseline=None),
            _variant_row(runs, "NN off", ("ablation", "nn_off"), "nftsmc_arbnn", trajectory=trajectory, baseline=MC),
            _variant_row(runs, "varpi = 0", ("ablation", "varpi_0"), "nftsmc_arbnn", trajectory=trajectory,
                         baseline=MC),
            _variant_row(runs, "NFTSMC+TDE (for reference)", MC, "nftsmc_tde", trajectory=trajectory, baseline=None),
        ]
        lines += _table(header, rows)
        lines.append("Switching gains delta, rho, varphi scaled (proposed controller):")
        lines.append("")
        rows = []
        for scale in GAIN_SCALES:
            variant = MC if scale == 1.0 else ("ablation", f"gain_x{scale:g}")
            rows.append(_variant_row(runs, f"x {scale:g}", variant, "nftsmc_arbnn", trajectory=trajectory, baseline=MC))
        lines += _table(header, rows)
        lines.append("TDE delay L in samples (the TDE uses a(t - L dt); control still at 10 kHz; L = 1, 2, 5, 10 is "
                     "the delay of a TDE at 10, 5, 2, 1 kHz):")
        lines.append("")
        rows = []
        for delay in TDE_DELAYS:
            variant = MC if delay == 1 else ("ablation", f"delay_{delay}")
            for ctrl in ("nftsmc_tde", "nftsmc_arbnn"):
                rows.append(_variant_row(runs, f"L = {delay}, {law_label(ctrl)}", variant, ctrl, trajectory=trajectory,
                                         baseline=MC))
        lines += _table(header, rows)
        lines.append("Payload scale (Up = scale x [0.5 sin t, 0.3 sin t] N m):")
        lines.append("")
        rows = []
        for scale in PAYLOAD_SCALES:
            variant = MC if scale == 1.0 else ("ablation", f"payload_x{scale:g}")
            for ctrl in ("nftsmc_tde", "nftsmc_arbnn"):
                rows.append(_variant_row(runs, f"x {scale:g}, {law_label(ctrl)}", variant, ctrl, trajectory=trajectory,
                                         baseline=MC))
        lines += _table(header, rows)
        payload_lines = []
        for scale in PAYLOAD_SCALES:
            variant = MC if scale == 1.0 else ("ablation", f"payload_x{scale:g}")
            parts = []
            for joint in (0, 1):
                p = runs.paired((*variant, "nftsmc_arbnn"), (*variant, "nftsmc_tde"), trajectory, "position", joint)
                if p is not None:
                    parts.append(f"J{joint + 1} x{fmt_ratio(p.ratio)} ({p.a_smaller}/{p.n} lower)")
            if parts:
                payload_lines.append(f"payload x {scale:g}: " + ", ".join(parts))
        if payload_lines:
            lines.append("Proposed / NFTSMC+TDE position RMSE as the payload grows: " + "; ".join(payload_lines) + ".")
            lines.append("")
    return lines


def section_pick_and_place(runs: Runs) -> list[str]:
    """Section 6: the pick-and-place scenario with the switched payload."""
    lines = ["## 6. Pick and place (after the paper's Fig. 2)", ""]
    lines.append(
        f"Reference `pick_and_place`: at rest on q = {list(PICK.pick)} rad, grasp at t = {PICK.grasp:g} s (the "
        f"payload torque [1.0, 0.5] N m switched on), minimum-jerk move to {list(PICK.place)} rad over "
        f"{PICK.carry[0]:g}-{PICK.carry[1]:g} s, release at {PICK.release:g} s (payload off), move back over "
        f"{PICK.back[0]:g}-{PICK.back[1]:g} s, at rest to the end. Plant otherwise as in the paper (model error, "
        "friction, noise, backlash). Mean [95 % t-interval] over the seeds; position errors in 1e-4 rad; peaks = "
        f"max |e| within {TRANSIENT_WINDOW:g} s after grasp / release."
    )
    lines.append("")
    header = ["controller", "RMSE J1", "RMSE J2", "RMSE during the carry J1, J2", "peak after grasp J1, J2",
              "peak after release J1, J2", "effort RMS J1, J2 [N m]"]
    rows = []
    key = ("pick_and_place", "switched_payload")
    nn_off = ("pick_and_place", "switched_payload_nn_off")
    cases = [(law_label(c), (*key, c)) for c in runs.controllers(key[0])]
    cases.append(("Proposed, NN off", (*nn_off, "nftsmc_arbnn")))
    for label, case in cases:
        pos = [runs.interval(case, "pick_and_place", "position", j) for j in (0, 1)]
        if pos[0] is None or pos[1] is None:
            continue

        def pair(name: str, scale: float = 1e-4, c: Key = case) -> str:
            vals = [runs.extra(c, "pick_and_place", f"{name}_{j}") for j in (1, 2)]
            if not vals[0]:
                return "n/a"
            return ", ".join(fmt_interval(mean_interval(v), scale) for v in vals)

        rows.append([label, fmt_interval(pos[0], 1e-4), fmt_interval(pos[1], 1e-4), pair("carry_rmse"),
                     pair("grasp_peak_error"), pair("release_peak_error"), pair("effort_rms", 1.0)])
    lines += _table(header, rows)
    for text, other in (("Proposed vs NFTSMC+TDE", (*key, "nftsmc_tde")),
                        ("Proposed vs Proposed with the NN off", (*nn_off, "nftsmc_arbnn"))):
        parts = []
        for j in (0, 1):
            p = runs.paired((*key, "nftsmc_arbnn"), other, "pick_and_place", "position", j)
            if p is not None:
                parts.append(f"J{j + 1}: ratio {fmt_ratio(p.ratio)}, lower in {p.a_smaller}/{p.n} seeds, paired "
                             f"difference [{fmt(p.difference.low / 1e-4)}, {fmt(p.difference.high / 1e-4)}] x 1e-4 rad")
        if parts:
            lines.append(f"{text} under the switched payload (position RMSE): " + "; ".join(parts) + ".")
            lines.append("")
    return lines


def section_weights(runs: Runs) -> tuple[list[str], str]:
    """Section 7: the NN weight norm (Fig. 17); (lines, verdict)."""
    lines = ["## 7. NN weights (the paper's Fig. 17)", ""]
    lines.append(
        "||W_hat|| of the proposed controller: final value, maximum, range after t = 1 s and the variation rate "
        "(total variation of ||W_hat|| per second), mean [95 % t-interval] over the seeds. The paper: "
        "\"since the periodic trajectory is easier to track, the weight changes are minor ... the aperiodic "
        "trajectory has a more significant vibration in the weight changes\"."
    )
    lines.append("")
    keys = ("nn_weight_norm_final", "nn_weight_norm_max", "nn_weight_range_after_1s", "nn_weight_variation_rate")
    header = ["trajectory", "final", "max", "range after 1 s", "variation rate [per s]"]
    rows = []
    rates: dict[str, list[float]] = {}
    for trajectory in PAPER_TRAJECTORIES:
        row = [trajectory]
        for k in keys:
            v = runs.extra((*MC, "nftsmc_arbnn"), trajectory, k)
            row.append(f"{mean_interval(v).mean:.3g} [{mean_interval(v).low:.3g}, {mean_interval(v).high:.3g}]"
                       if v else "n/a")
        rates[trajectory] = runs.extra((*MC, "nftsmc_arbnn"), trajectory, "nn_weight_variation_rate")
        rows.append(row)
    lines += _table(header, rows)
    verdict = "not run"
    a, b = rates.get("periodic", []), rates.get("aperiodic", [])
    if len(a) >= 2 and len(a) == len(b):
        p = paired(a, b)
        more = p.difference.high < 0
        verdict = ("**holds**" if more else "**does not hold**" if p.difference.low > 0 else "**not shown**")
        lines.append(f"Claim *the aperiodic trajectory makes the weights vary more than the periodic one*: "
                     f"{verdict} (variation rate periodic / aperiodic = {fmt_ratio(p.ratio)}, periodic lower in "
                     f"{p.a_smaller}/{p.n} seeds).")
        lines.append("")
    return lines, verdict


def section_graph(checks: Sequence[GraphCheck]) -> list[str]:
    """Section 8: the graph spot check against the in-process engine."""
    lines = ["## 8. Graph spot check", ""]
    if not checks:
        return [*lines, "Not run (`--graph-cells 0`).", ""]
    lines.append(
        "The same configuration through the ROS 2 graph (`run_graph`: plant, controller, recorder as processes, "
        "lockstep, bag) and in process (seed 0). `identical`: every sample of " +
        ", ".join(f"`{s}`" for s in ("position", "velocity", "effort", "reference_position", "sliding_surface",
                                      "u_tde", "u_nn")) + " is bitwise equal."
    )
    lines.append("")
    header = ["cell", "duration", "steps", "identical", "max abs sample difference", "max RMSE difference",
              "graph wall time"]
    rows = []
    for c in checks:
        if c.error:
            rows.append([f"{law_label(c.controller)} / {c.trajectory}", f"{c.duration:g} s", "-",
                         f"**failed**: {c.error}", "-", "-", f"{c.wall_s:.1f} s"])
            continue
        rows.append([f"{law_label(c.controller)} / {c.trajectory}", f"{c.duration:g} s", str(c.steps),
                     "yes" if c.identical else "**no**", f"{c.max_abs_difference:.3g}", f"{c.score_difference:.3g}",
                     f"{c.wall_s:.1f} s"])
    return lines + _table(header, rows)


def _ratio_text(runs: Runs, a: Key, b: Key, trajectory: str, joint: int) -> str | None:
    p = runs.paired(a, b, trajectory, "position", joint)
    return None if p is None else f"x{fmt_ratio(p.ratio)} ({p.a_smaller}/{p.n} lower)"


def summary_decomposition(runs: Runs) -> list[str]:
    """What the ARBNN itself adds: the proposed law against itself with the NN off and with varpi = 0."""
    proposed = (*MC, "nftsmc_arbnn")
    parts_nn, parts_varpi = [], []
    nn_effect, varpi_effect = [], []
    for trajectory in PAPER_TRAJECTORIES:
        for joint in (0, 1):
            nn = runs.paired(proposed, ("ablation", "nn_off", "nftsmc_arbnn"), trajectory, "position", joint)
            varpi = runs.paired(proposed, ("ablation", "varpi_0", "nftsmc_arbnn"), trajectory, "position", joint)
            if nn is not None:
                parts_nn.append(f"{trajectory} J{joint + 1} x{fmt_ratio(nn.ratio)} ({nn.a_smaller}/{nn.n} lower)")
                nn_effect.append(abs(nn.ratio - 1.0))
            if varpi is not None:
                parts_varpi.append(f"{trajectory} J{joint + 1} x{fmt_ratio(varpi.ratio)} "
                                   f"({varpi.a_smaller}/{varpi.n} lower)")
                varpi_effect.append(abs(varpi.ratio - 1.0))
    if not parts_nn:
        return []
    line = ("- What the ARBNN itself adds: position RMSE of the proposed law / the same law with the NN switched off "
            "(varpi s kept): " + "; ".join(parts_nn) + ". The proposed law / the same with varpi = 0 (NN kept): "
            + "; ".join(parts_varpi) + ".")
    if varpi_effect and max(nn_effect) < 0.01 <= min(varpi_effect):
        line += (f" The network changes the position RMSE by at most {fmt(100 * max(nn_effect))} % in any cell; "
                 "the improvement of the proposed controller over NFTSMC+TDE comes from the varpi s term of its law, "
                 "not from the ARBNN.")
    elif max(nn_effect) >= 0.01:
        line += f" The network changes the position RMSE by up to {fmt(100 * max(nn_effect))} %."
    return [line]


def summary_ablations(runs: Runs) -> list[str]:
    """One line each: gains, delay (with any effort blow-up), payload, pick and place."""
    lines = []
    proposed = "nftsmc_arbnn"
    for trajectory in PAPER_TRAJECTORIES:
        best = []
        for joint in (0, 1):
            means = {}
            for scale in GAIN_SCALES:
                variant = MC if scale == 1.0 else ("ablation", f"gain_x{scale:g}")
                iv = runs.interval((*variant, proposed), trajectory, "position", joint)
                if iv is not None:
                    means[scale] = iv.mean
            if means:
                best.append(f"J{joint + 1} x{min(means, key=means.__getitem__):g}")
        if best:
            lines.append(f"- Switching-gain sweep ({trajectory}): the lowest position RMSE of the proposed controller "
                         f"is at gains scaled by {', '.join(best)} (the stability-derived gains are x1).")
    blown = []
    for r_key in sorted({(t.task.variant, t.task.controller, t.task.trajectory) for t in runs.all
                         if t.task.group == "ablation"}):
        name, controller, trajectory = r_key
        effort = runs.extra(("ablation", name, controller), trajectory, "effort_rms_1")
        base = runs.extra((*MC, controller), trajectory, "effort_rms_1")
        if effort and base:
            ratio = (sum(effort) / len(effort)) / (sum(base) / len(base))
            if ratio > 5.0:
                blown.append(f"{name} {law_label(controller)} {trajectory} ({fmt(sum(effort) / len(effort))} N m, "
                             f"x{fmt(ratio)})")
    if blown:
        lines.append("- Commanded torque RMS (joint 1) above 5x the baseline, i.e. a chattering control loop that no "
                     "motor would follow, though the position RMSE stays small: " + "; ".join(blown) + ".")
    for trajectory in PAPER_TRAJECTORIES:
        parts = []
        for scale in PAYLOAD_SCALES:
            variant = MC if scale == 1.0 else ("ablation", f"payload_x{scale:g}")
            texts = [_ratio_text(runs, (*variant, proposed), (*variant, "nftsmc_tde"), trajectory, j) for j in (0, 1)]
            if all(texts):
                parts.append(f"x{scale:g}: J1 {texts[0]}, J2 {texts[1]}")
        if parts:
            lines.append(f"- Payload scale ({trajectory}), Proposed / NFTSMC+TDE position RMSE: " + "; ".join(parts)
                         + ".")
    key = ("pick_and_place", "switched_payload")
    texts = [_ratio_text(runs, (*key, proposed), (*key, "nftsmc_tde"), "pick_and_place", j) for j in (0, 1)]
    off = [_ratio_text(runs, (*key, proposed), ("pick_and_place", "switched_payload_nn_off", proposed),
                       "pick_and_place", j) for j in (0, 1)]
    if all(texts):
        line = (f"- Pick and place (switched payload), Proposed / NFTSMC+TDE position RMSE: J1 {texts[0]}, "
                f"J2 {texts[1]}")
        if all(off):
            line += f"; Proposed / Proposed with the NN off: J1 {off[0]}, J2 {off[1]}"
        lines.append(line + " (section 6).")
    return lines


def section_summary(runs: Runs, verdicts: Sequence[tuple[Claim, str]], weights_verdict: str,
                    checks: Sequence[GraphCheck]) -> list[str]:
    """The summary at the top of the report."""
    lines = ["## Summary", ""]
    held = [c for c, v in verdicts if v == "**holds**"]
    tested = [(c, v) for c, v in verdicts if not v.startswith("**not tested**")]
    if tested:
        untested = len(verdicts) - len(tested)
        lines.append(f"- Of the paper's {len(verdicts)} ranking claims of Section 4.2, "
                     + (f"{len(tested)} could be tested with the laws run ({untested} need a law not run); "
                        if untested else "")
                     + f"{len(held)} hold significantly over the seeds; the verdict of each is in section 3:")
        for claim, verdict in tested:
            lines.append(f"  - {claim.text}: {verdict}")
    else:
        lines.append(f"- The paper's {len(verdicts)} ranking claims of Section 4.2 compare laws that were not run "
                     "(section 3).")
    lines.append(f"- Fig. 17 (the aperiodic trajectory makes the NN weights vary more): {weights_verdict}.")
    for trajectory in PAPER_TRAJECTORIES:
        parts = []
        for joint in (0, 1):
            p = runs.mc_paired("nftsmc_arbnn", "nftsmc_tde", trajectory, "position", joint)
            paper_a, paper_b = paper_rmse(trajectory, "nftsmc_arbnn"), paper_rmse(trajectory, "nftsmc_tde")
            if p is not None and paper_a and paper_b:
                theirs = paper_a["position"][joint] / paper_b["position"][joint]
                parts.append(f"J{joint + 1} x{fmt_ratio(p.ratio)} (paper x{fmt(theirs)}, "
                             f"lower in {p.a_smaller}/{p.n} seeds)")
        if parts:
            lines.append(f"- Proposed over NFTSMC+TDE, {trajectory} position RMSE, Proposed / NFTSMC+TDE: "
                         + "; ".join(parts) + ".")
    lines += summary_decomposition(runs)
    lines += summary_ablations(runs)
    smc = ("nftsmc", "nftsmc_tde", "nftsmc_arbnn")
    spreads = []
    for trajectory in PAPER_TRAJECTORIES:
        for joint in (0, 1):
            means = [iv.mean for c in smc if (iv := runs.interval((*MC, c), trajectory, "velocity", joint))]
            if means:
                spreads.append((max(means) - min(means)) / min(means))
    if spreads:
        lines.append("- Velocity RMSE (low-passed velocity against qd'): the three sliding-mode controllers differ by "
                     f"at most {fmt(100 * max(spreads))} % in any cell; the filter's lag (tau = 0.2 s) dominates the "
                     "metric, so velocity rankings among them rest on small differences (see section 3 for their "
                     "significance).")
    outside = 0
    total = 0
    for trajectory in PAPER_TRAJECTORIES:
        for ctrl in runs.controllers():
            paper = paper_rmse(trajectory, ctrl)
            for metric, joint in CELLS:
                iv = runs.interval((*MC, ctrl), trajectory, metric, joint)
                if paper and iv is not None:
                    total += 1
                    outside += not (iv.minimum <= paper[metric][joint] <= iv.maximum)
    seeds = len(runs.get((*MC, "pid"), "periodic"))
    lines.append(f"- The paper's single values lie outside the range (min-max) of our {seeds} seeds in {outside} of "
                 f"{total} cells (section 1): where they do, noise does not explain the difference.")
    bad = [c for c in checks if c.error or not c.identical]
    if checks:
        lines.append(f"- Graph spot check: {len(checks) - len(bad)} of {len(checks)} cells give bitwise the same "
                     "samples through the ROS graph as in process (section 8).")
    if runs.failures():
        lines.append(f"- {len(runs.failures())} runs failed (a state that became non-finite, or a law that raised or "
                     "returned a non-finite or misshapen command): listed at the end.")
    lines.append("")
    return lines


# ---------------------------------------------------------------- the report


def render(settings: Settings, results: Sequence[TaskResult], checks: Sequence[GraphCheck], *, command: str,
           wall_s: float, jobs: int, provenance: dict[str, str], figures: Sequence[Path],
           incomplete: str | None = None) -> str:
    """The whole results.md (``incomplete``: why planned runs are missing, said at the top)."""
    runs = Runs(results)
    commit = provenance.get("commit", "unknown")
    dirty = provenance.get("dirty", "")
    head = [
        "# Results: the paper's claims under noise, ablations and pick and place",
        "",
        f"Generated by `{command}` -- do not edit; re-run the command.",
        "",
        f"Code {commit}{' ' + dirty if dirty else ''}; {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}; "
        f"{len(results)} runs of {settings.duration:g} s (dt = 1e-4 s) on the {settings.engine} engine "
        f"({jobs} {'threads' if settings.engine == 'batch' else 'processes'}), "
        f"{wall_s / 60:.1f} min wall (Python {platform.python_version()}). Noise seeds 0..{settings.seeds - 1}; "
        "a seed gives every controller the same disturbance sequence, so comparisons are paired by seed. "
        "Intervals: 95 % Student-t intervals of the mean over the seeds (mean +- t(0.975, n-1) sd / sqrt(n)). "
        "Every number below comes from runs this command made; the paper's values are quoted beside them.",
        "",
    ]
    if incomplete is not None:
        head += [f"**Incomplete: {incomplete}. The tables hold only the runs that finished; no figures were "
                 "drawn.**", ""]
    if settings.quick:
        head += ["**Quick smoke run (`--quick`): too short and too few seeds for any conclusion.**", ""]
    claims, verdicts = section_claims(runs)
    weights, weights_verdict = section_weights(runs)
    body = (
        section_summary(runs, verdicts, weights_verdict, checks)
        + section_tables(runs, settings) + section_ranking(runs) + claims + section_arbnn(runs)
        + section_ablations(runs) + section_pick_and_place(runs) + weights + section_graph(checks)
    )
    tail = ["## Figures", ""]
    tail += [f"- [{p.name}]({p.relative_to(settings.out).as_posix()})" for p in figures if p.suffix == ".png"]
    tail.append("")
    for p in figures:
        if p.suffix == ".png" and p.name.startswith("study-"):
            tail += [f"![{p.stem}]({p.relative_to(settings.out).as_posix()})", ""]
    if runs.failures():
        tail += ["## Failed runs", ""]
        tail += [f"- {r.task.group}/{r.task.variant} {r.task.controller} {r.task.trajectory} seed {r.task.seed}: "
                 f"{r.error}" for r in runs.failures()]
        tail.append("")
    return "\n".join(head + body + tail)
