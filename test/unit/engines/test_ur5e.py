"""A 6-DOF arm: every paper law on the UR5e (``config/arms/ur5e``), in process and in the batch engine.

The gains are arm-tune's (the commands are in the files' comments). Each run is the same in
both engines bit for bit (every signal, six columns each), every joint tracks its reference
to within 5 % of the reference's amplitude (RMSE; the amplitudes of docs/arms.md: 0.5 rad on
every joint periodic, 0.5 and 0.3 rad alternating aperiodic), and no command leaves UR's joint
torque limits, the URDF's ``<limit effort>`` (150, 150, 150, 28, 28, 28 N m).
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.analysis.metrics import score_run
from arm_controller.engines.batch import Job, run_batch
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_sim import model

ARM = config_dir() / "arms" / "ur5e"
PAPER_LAWS = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")
AMPLITUDE = {"periodic": (0.5,) * 6, "aperiodic": (0.5, 0.3) * 3}  # rad, per joint (docs/arms.md)
DURATION = 1.0  # s: 10,000 steps, both engines, eight runs (PID needs most of it to integrate the gravity away)


def _effort_limits() -> np.ndarray:
    pin = pytest.importorskip("pinocchio", reason="pin (Pinocchio, a test dependency) is not installed")
    urdf = model.urdf_path(load_plant(ARM, {}).model_urdf)
    return np.asarray(pin.buildModelFromUrdf(str(urdf)).effortLimit, dtype=float)


def test_the_urdf_carries_urs_joint_torque_limits() -> None:
    assert _effort_limits().tolist() == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]


@pytest.mark.parametrize("trajectory", ["periodic", "aperiodic"])
@pytest.mark.parametrize("law", PAPER_LAWS)
def test_every_law_tracks_the_ur5e_the_same_in_process_and_in_the_batch_engine(law: str, trajectory: str) -> None:
    plant = load_plant(ARM, {"duration": DURATION})
    control = load_controller(ARM, law, {"trajectory": trajectory})
    assert plant.joints == control.joints == 6
    local = run_inprocess(plant, control)
    (outcome,) = run_batch([Job(plant, control)], record=True)
    assert outcome.error is None and outcome.result is not None
    for name, values in local.signals.items():
        assert values.shape == (plant.steps, 6), name
        assert np.array_equal(outcome.result[name].view(np.int64), values.view(np.int64)), name
    scores = score_run(local)
    assert outcome.scores == scores
    bound = 0.05 * np.asarray(AMPLITUDE[trajectory])
    assert np.all(np.asarray(scores.position) < bound), (scores.position, bound)
    assert np.abs(local["position"] - local["reference_position"]).max() < 0.1  # no divergence, no excursion
    assert np.all(np.abs(local["effort"]).max(axis=0) <= _effort_limits())
