"""A 6-DOF arm: every paper law on the UR5e (``config/arms/ur5e``), in process and in the batch engine.

The gains are arm-tune's (the commands are in the files' comments). Each run is the same in
both engines bit for bit (every signal, six columns each), every joint tracks its reference
to within 5 % of the reference's amplitude (10 % for NFTSMC; RMSE; the amplitudes of docs/arms.md: 0.5 rad on
every joint periodic, 0.5 and 0.3 rad alternating aperiodic), and no command of PID and the two
TDE laws leaves UR's joint torque limits, the URDF's ``<limit effort>`` (150, 150, 150, 28, 28,
28 N m); NFTSMC tracks only beyond the shoulder's (docs/arms.md, "The UR5e").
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
    # 5 % of the amplitude; NFTSMC's wrist 3 (1e-4 kg m^2, switching at k ~ 1.5e4 rad/s^2) chatters to 4-7 %
    share = 0.1 if law == "nftsmc" else 0.05
    bound = share * np.asarray(AMPLITUDE[trajectory])
    assert np.all(np.asarray(scores.position) < bound), (scores.position, bound)
    assert np.abs(local["position"] - local["reference_position"]).max() < 0.1  # no divergence, no excursion
    peak = np.abs(local["effort"]).max(axis=0)
    if law == "nftsmc":
        # Without the TDE the switching gain must exceed the wrists' uncertainty (k ~ 1e4 rad/s^2 on wrist 3),
        # which M0 couples into the shoulder: it tracks only beyond the shoulder's limit (docs/arms.md).
        assert peak[1] > _effort_limits()[1]
    else:
        assert np.all(peak <= _effort_limits()), peak
