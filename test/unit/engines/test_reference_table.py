"""engines.inprocess.reference_table: the registered reference at every stamp, as one array.

The table every engine takes (in process, batch) must hold exactly what the controller
node computes per sample (``sample(t)``), so it is compared bit for bit with the samples.
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller import trajectories
from arm_controller.engines.inprocess import reference_table
from arm_controller.trajectories import ReferenceSample, make_reference


@pytest.mark.parametrize("joints", [2, 3, 6])
@pytest.mark.parametrize("name", ["periodic", "aperiodic", "pick_and_place"])
def test_the_table_is_the_samples_bit_for_bit(name: str, joints: int) -> None:
    steps, dt_ns = 2_000, 100_000
    sample = make_reference(name, joints).sample
    want = np.array([sample(k * dt_ns * 1e-9) for k in range(steps)], dtype=float)
    got = reference_table(name, steps, dt_ns, joints)
    assert got.shape == (steps, 3, joints)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))


class _Ragged:
    """A reference whose velocity has a joint too many and acceleration one too few."""

    def sample(self, t: float) -> ReferenceSample:
        return ReferenceSample((t, t), (t, t, t), (t,))


def test_a_reference_of_the_wrong_shape_is_refused_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(trajectories.TRAJECTORIES, "ragged", _Ragged)
    with pytest.raises(ValueError, match=r"reference 'ragged': its samples are not \(qd, qd', qd''\) of 2 joints"):
        reference_table("ragged", 10, 100_000, 2)


class _WrongTable:
    """A reference whose table lacks a sample."""

    def sample(self, t: float) -> ReferenceSample:
        return ReferenceSample((t, t), (t, t), (t, t))

    def table(self, steps: int, dt_ns: int) -> np.ndarray:
        return np.zeros((steps - 1, 3, 2))


def test_a_table_of_the_wrong_shape_is_refused_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(trajectories.TRAJECTORIES, "short", _WrongTable)
    with pytest.raises(ValueError, match=r"reference 'short': its table is \(9, 3, 2\), not \(steps, 3, joints\)"):
        reference_table("short", 10, 100_000, 2)
