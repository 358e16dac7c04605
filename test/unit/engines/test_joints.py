"""Joint vectors everywhere: every paper law on the three-link toy arm, in process and in the batch engine.

The arm is ``urdf/three_link.urdf`` with its configuration ``config/arms/three_link/``
(docs/arms.md): the plant and the model-based laws' nominal model are the URDF's chain
(arm_sim.model), the reference the paper's formulas extended per joint. Each law's run is
the same in both engines bit for bit (every signal, three columns each, and the NN weight
norm), tracks its reference, and a law configured for another number of joints is refused.
The example plugin's run on this arm is in test/packaging/test_plugins.py (it needs installing).
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.analysis.metrics import score_run
from arm_controller.engines.batch import Job, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_controller.result import SIGNALS
from arm_sim.params import ConfigError

ARM = config_dir() / "arms" / "three_link"
PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")


@pytest.mark.parametrize("law", PAPER_LAWS)
def test_every_law_on_three_joints_is_the_same_in_process_and_in_the_batch_engine(law: str) -> None:
    plant = load_plant(ARM, {"duration": 0.5, "seed": 4})
    control = load_controller(ARM, law, {"trajectory": "periodic"})
    assert plant.joints == control.joints == 3
    local = run_inprocess(plant, control)
    (outcome,) = run_batch([Job(plant, control)], record=True)
    assert outcome.error is None and outcome.result is not None
    assert set(outcome.result.signals) == set(local.signals) and set(SIGNALS) <= set(local.signals)
    for name, values in local.signals.items():
        assert values.shape == (plant.steps, 3), name
        assert np.array_equal(outcome.result[name].view(np.int64), values.view(np.int64)), name
    assert np.array_equal(outcome.result.nn_weight_norm.view(np.int64), local.nn_weight_norm.view(np.int64))
    assert local.records_weights == (law == "nftsmc_arbnn")
    assert (local.nn_weight_norm.max() > 0) == local.records_weights
    scores = score_run(local)
    assert outcome.scores == scores and len(scores.position) == 3
    # The law controls every joint: the position error stays small (the run starts on the reference).
    assert max(scores.position) < 0.05, scores
    assert np.abs(local["position"] - local["reference_position"]).max() < 0.2


def test_the_third_joint_is_driven_and_the_paper_joints_take_the_paper_reference() -> None:
    plant = load_plant(ARM, {"duration": 0.2})
    local = run_inprocess(plant, load_controller(ARM, "nftsmc_arbnn", {"trajectory": "periodic"}))
    ref = local["reference_position"]
    t = local.time
    assert np.array_equal(ref[:, 0], 0.5 * np.sin(t)) and np.array_equal(ref[:, 2], -ref[:, 0])
    assert np.abs(local["effort"][:, 2]).max() > 0.1  # the third joint's own torque, not a copy of a pair


def test_a_law_for_two_joints_is_refused_on_three_with_a_line_naming_joint_names() -> None:
    plant = load_plant(ARM, {"duration": 0.01})
    two = load_controller(config_dir(), "pid", {})
    with pytest.raises(ConfigError, match=r"parameter 'joint_names': got 2 names .* the plant's arm has 3 joints"):
        run_inprocess(plant, two)
    with pytest.raises(ConfigError, match="joint_names"):
        list(run_batch([Job(plant, two)]))


def test_a_model_based_law_needs_the_urdf_joints() -> None:
    with pytest.raises(ConfigError, match=r"parameter 'joint_names': got \['joint1', 'joint2', 'wrist'\]; "
                                          r"expected the URDF's joints in order \['joint1', 'joint2', 'joint3'\]"):
        load_controller(ARM, "nftsmc", {"joint_names": ["joint1", "joint2", "wrist"]})
    with pytest.raises(ConfigError, match=r"parameter 'c1': got 2 values \[1120.0, 320.0\]; expected a list of 3 "
                                          "floats, one per joint"):
        load_controller(ARM, "nftsmc", {"c1": [1120.0, 320.0]})
    with pytest.raises(ConfigError, match=r"parameter 'disturbance_bound': got 2 values"):
        load_plant(ARM, {"disturbance_bound": [0.01, 0.01]})
