"""arm_controller.analysis.report: the tables beside the paper's values, and the JSON contract."""

from __future__ import annotations

import math

import pytest

from arm_controller.analysis.metrics import Scores
from arm_controller.analysis.paper import paper_rmse
from arm_controller.analysis.report import RunSummary, format_seed_tables, format_tables
from arm_controller.analysis.stats import mean_interval
from arm_controller.controllers import registry
from arm_controller.result import COMPLETE, DIVERGED, INTERRUPTED, RunStatus


def summary(controller: str = "pid", trajectory: str = "periodic", scores: Scores | None = None,
            status: RunStatus | None = None, bag: str | None = None) -> RunSummary:
    if scores is None:
        paper = paper_rmse(trajectory, controller)
        assert paper is not None
        scores = Scores(paper["position"], paper["velocity"])
    return RunSummary(controller, trajectory, "inprocess", 0, 10.0, 100_000, scores, 1.23456, bag, status)


def test_a_run_equal_to_the_paper_has_ratio_one_in_every_cell() -> None:
    text = format_tables([summary("nftsmc_arbnn")])
    lines = text.splitlines()
    assert lines[0].startswith("Table 2: RMSE, periodic trajectory, in 0.0001 rad")
    assert "(engine inprocess, seed 0, 10 s;" in lines[0]
    (row,) = [line for line in lines if line.startswith(registry.label("nftsmc_arbnn"))]
    cells = row.split(" | ")[1:]
    assert len(cells) == 4
    for cell in cells:
        ours, paper, ratio = cell.split()
        assert ours == paper and ratio == "1.00"
    assert cells[0].split()[0] == "0.080"  # joint 1 position in the table's unit (1e-4 rad)


def test_one_table_per_trajectory_in_order_of_appearance() -> None:
    text = format_tables([summary("pid", "aperiodic"), summary("pid", "periodic"), summary("nftsmc", "aperiodic")])
    heads = [line for line in text.splitlines() if line.startswith("Table")]
    assert [h.split(":")[0] for h in heads] == ["Table 3", "Table 2"]
    assert text.count(registry.label("pid")) == 2


def test_a_trajectory_or_law_the_paper_has_not_shows_dashes() -> None:
    scores = Scores((0.5, 0.25), (1.0, 2.0))
    text = format_tables([summary("pid", "pick_and_place", scores)])
    head, *_rest = text.splitlines()
    assert head.startswith("Table: RMSE, pick_and_place trajectory, in 1 rad")
    (row,) = [line for line in text.splitlines() if line.startswith(registry.label("pid"))]
    assert row.split(" | ")[1].split() == ["0.500", "-", "-"]


@pytest.mark.parametrize("seeds", [1, 3])
def test_a_third_party_law_under_a_paper_name_gets_no_paper_values(seeds: int) -> None:
    """A bag of another distribution's ``pid`` is not the paper's PID: no paper value, no ratio."""
    import dataclasses

    runs = [dataclasses.replace(summary("pid"), seed=k, label="Impostor PID", law="arm-hostile-impostor 0.3.0")
            for k in range(seeds)]
    ours = [dataclasses.replace(summary("pid"), seed=k, law="arm-controller 0.1.0") for k in range(seeds)]
    for table, law in ((runs, "Impostor PID"), (ours, registry.label("pid"))):
        text = format_tables(table) if seeds == 1 else format_seed_tables(table)
        (row,) = [line for line in text.splitlines() if line.startswith(law)]
        cell = row.split(" | ")[1].split()
        if law == "Impostor PID":
            assert cell[-2:] == ["-", "-"], row
        else:
            assert cell[-1] == "1.00", row


def test_a_diverged_run_shows_where_not_numbers_and_null_rmse() -> None:
    status = RunStatus(DIVERGED, 0.0014, 100_000, 14)
    run = summary(scores=Scores((math.inf, 1.0), (1.0, 1.0)), status=status, bag="b")
    text = format_tables([run])
    assert text.count("diverged at t = 0.0014 s") == 5  # four cells and the footnote
    assert f"* {registry.label('pid')}: diverged at t = 0.0014 s, 14 of 100000 planned steps recorded (b)" in text
    out = run.as_json()
    assert out["rmse"] is None and out["status"] == DIVERGED and out["planned_steps"] == 100_000


def test_an_incomplete_run_is_starred_with_a_footnote() -> None:
    run = summary(status=RunStatus(INTERRUPTED, 5.0, 100_000, 50_000, detail="SIGINT"), bag="bag1")
    text = format_tables([run])
    (row,) = [line for line in text.splitlines() if line.startswith(registry.label("pid"))]
    assert all(cell.split()[0].endswith("*") for cell in row.split(" | ")[1:])
    assert "50000 of 100000 planned steps recorded: SIGINT (bag1)" in text
    assert run.marked and not summary(status=RunStatus(COMPLETE, 10.0, 1, 1)).marked


def test_a_value_that_is_not_finite_never_prints_as_a_number() -> None:
    run = summary(scores=Scores((math.nan, 0.01), (0.1, math.inf)))
    (row,) = [line for line in format_tables([run]).splitlines() if line.startswith(registry.label("pid"))]
    assert row.count("not finite") == 2
    assert run.as_json()["rmse"] == {"position": [None, 0.01], "velocity": [0.1, None]}


def test_json_contract() -> None:
    out = summary(bag="runs/pid-periodic").as_json()
    assert list(out) == ["controller", "trajectory", "engine", "seed", "duration_s", "steps", "rmse", "wall_s",
                         "bag"]
    assert out["wall_s"] == 1.235 and out["controller"] == "pid"
    assert "status" not in summary().as_json() and "bag" not in summary().as_json()
    status = RunStatus(INTERRUPTED, math.nan, 0, 3)
    assert summary(status=status).as_json()["status_time_s"] is None


def _columns(line: str) -> list[int]:
    return [i for i, ch in enumerate(line) if ch == "|"]


def test_a_long_label_or_note_widens_its_column_and_keeps_the_table_aligned(monkeypatch: pytest.MonkeyPatch) -> None:
    long = "Super-twisting SMC (plugin)"
    monkeypatch.setattr(registry, "label", lambda name: long if name == "pid" else name.upper())
    diverged = summary("nftsmc", status=RunStatus(DIVERGED, 0.00141421, 100_000, 14), bag="b",
                       scores=Scores((1.0, 1.0), (1.0, 1.0)))
    lines = format_tables([summary("pid"), summary("nftsmc_arbnn"), diverged]).splitlines()
    table = [line for line in lines[1:] if "|" in line]
    assert len(table) == 5 and any(line.startswith(long + " | ") for line in table)
    assert all(_columns(line) == _columns(table[0]) for line in table), "\n".join(table)
    rule = next(line for line in lines if line.startswith("---"))
    assert len(rule) == len(table[1])


def test_several_seeds_give_one_pair_of_tables_with_mean_and_interval() -> None:
    values = [1.0e-4, 1.2e-4, 1.1e-4, 1.3e-4]
    runs = [RunSummary(c, t, "batch", seed, 10.0, 100_000, Scores((v, v), (v, v)), 0.1)
            for seed, v in enumerate(values) for t in ("periodic", "aperiodic") for c in ("pid", "nftsmc_arbnn")]
    text = format_seed_tables(runs)
    heads = [line for line in text.splitlines() if line.startswith("Table")]
    assert [h.split(":")[0] for h in heads] == ["Table 2", "Table 3"]  # one pair, not one per seed
    assert "4 seeds 0-3" in heads[0] and "95 % t-interval" in heads[0]
    iv = mean_interval(values)
    (row,) = [line for line in text.splitlines() if line.startswith(registry.label("pid"))][:1]
    ours, pm, spread, paper, ratio = row.split(" | ")[1].split()
    assert (ours, pm, spread) == (f"{iv.mean / 1e-4:.3f}", "±", f"{(iv.high - iv.mean) / 1e-4:.3f}")
    assert paper == "282.000" and ratio == f"{iv.mean / 282e-4:.2f}"
    table = [line for line in text.splitlines()[:7] if "|" in line]
    assert all(_columns(line) == _columns(table[0]) for line in table)
    # A seed whose run failed is said, not hidden.
    text = format_seed_tables(runs[1:])
    assert "* PID: 3 of 4 seeds (the other runs failed)" in text


@pytest.mark.parametrize("seeds", [1, 3])
def test_an_arm_of_three_joints_has_a_column_pair_per_joint_the_paper_beside_the_first_two(seeds: int) -> None:
    paper = paper_rmse("periodic", "pid")
    assert paper is not None
    scores = Scores((*paper["position"], 2e-4), (*paper["velocity"], 3e-4))
    runs = [RunSummary("pid", "periodic", "graph", seed, 1.0, 10_000, scores, 0.1) for seed in range(seeds)]
    lines = (format_tables(runs) if seeds == 1 else format_seed_tables(runs)).splitlines()
    assert [h.strip() for h in lines[1].split(" | ")[1:]] == [
        "J1 position", "J1 velocity", "J2 position", "J2 velocity", "J3 position", "J3 velocity"]
    (row,) = [line for line in lines if line.startswith(registry.label("pid"))]
    cells = [c.split() for c in row.split(" | ")[1:]]
    assert len(cells) == 6 and all(c[-1] == "1.00" for c in cells[:4])  # ours equals the paper's on joints 1, 2
    assert cells[4][0] == "2.000" and cells[4][-2:] == ["-", "-"]  # joint 3: ours (1e-4 rad), no paper value
    assert len({len(line) for line in lines[1:4]}) == 1  # headings, sub-headings and rule aligned


def test_the_papers_arm_keeps_the_papers_four_columns() -> None:
    lines = format_tables([summary("pid")]).splitlines()
    assert [h.strip() for h in lines[1].split(" | ")[1:]] == ["J1 position", "J1 velocity", "J2 position",
                                                              "J2 velocity"]
