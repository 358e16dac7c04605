"""Which trials hold their parameter set (tuning.shared.holds_parameters): only results that count, or work in hand."""

from __future__ import annotations

from typing import Any

import optuna
import pytest
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState

from arm_controller.tuning.shared import holds_parameters

RUNS = [{"position": [0.1, 0.2]}]  # what _tell records before it tells the value


def _trial(state: TrialState, **user_attrs: Any) -> optuna.trial.FrozenTrial:
    return optuna.trial.create_trial(state=state, params={"c1": 1.0}, distributions={"c1": FloatDistribution(0, 2)},
                                     user_attrs=user_attrs, value=1.0 if state == TrialState.COMPLETE else None)


@pytest.mark.parametrize(("state", "attrs", "held"), [
    (TrialState.COMPLETE, {"runs": RUNS}, True),
    (TrialState.RUNNING, {}, True),
    (TrialState.PRUNED, {}, True),
    (TrialState.FAIL, {"runs": RUNS, "error": "law 'x' diverged at t = 0.2 s"}, True),  # failed by its runs
    (TrialState.FAIL, {}, False),  # interrupted, or its driver died before the runs came back
    (TrialState.FAIL, {"duplicate_of": 3}, False),
    (TrialState.FAIL, {"runs": RUNS}, False),  # its driver killed between recording the runs and telling
])
def test_a_trial_holds_its_parameters_only_when_its_result_counts_or_is_coming(
        state: TrialState, attrs: dict[str, Any], held: bool) -> None:
    assert holds_parameters(_trial(state, **attrs)) is held
