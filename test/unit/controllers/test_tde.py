"""arm_controller.controllers.blocks.tde: the estimate uses exactly the samples L steps back (Eqs. 40-43)."""

from __future__ import annotations

import pytest

from arm_controller.controllers.blocks import tde
from arm_controller.controllers.blocks.tde import ALIGNMENTS, TimeDelayEstimator

STEPS = 30


def measured(k: int) -> tuple[float, float]:
    return (1000.0 + k, -2000.0 - 3.0 * k)  # distinct at every step and per joint


def model(k: int) -> tuple[float, float]:
    return (0.5 * k * k + 0.125, 7.0 * k - 0.25)


def drive(tde: TimeDelayEstimator, none_until: int = -1) -> list[tuple[float, float]]:
    """The controller's protocol: at step k push a_k (None early), then record g_k."""
    out = []
    for k in range(STEPS):
        out.append(tde.estimate(None if k <= none_until else measured(k)))
        tde.record(model(k))
    return out


@pytest.mark.parametrize("delay", [1, 2, 5])
@pytest.mark.parametrize("alignment", ALIGNMENTS)
def test_uses_exactly_the_samples_l_back(delay, alignment):
    out = drive(TimeDelayEstimator(delay, alignment))
    # central: the acceleration pushed at step k - L + 1; backward: at k - L. Model: at k - L.
    lag = delay - 1 if alignment == "central" else delay
    for k in range(STEPS):
        if k < delay:
            assert out[k] == (0.0, 0.0), k  # not enough history yet
        else:
            a, g = measured(k - lag), model(k - delay)
            assert out[k] == (a[0] - g[0], a[1] - g[1]), (k, out[k])


@pytest.mark.parametrize("delay", [1, 2, 5])
@pytest.mark.parametrize("alignment", ALIGNMENTS)
def test_none_acceleration_gives_zero(delay, alignment):
    none_until = 1  # the measurement has no acceleration for the first two samples
    out = drive(TimeDelayEstimator(delay, alignment), none_until=none_until)
    lag = delay - 1 if alignment == "central" else delay
    for k in range(STEPS):
        if k < delay or k - lag <= none_until:
            assert out[k] == (0.0, 0.0), k
        else:
            a, g = measured(k - lag), model(k - delay)
            assert out[k] == (a[0] - g[0], a[1] - g[1]), k


def test_first_non_zero_step():
    for delay in (1, 2, 5):
        for alignment in ALIGNMENTS:
            out = drive(TimeDelayEstimator(delay, alignment))
            first = next(k for k, v in enumerate(out) if v != (0.0, 0.0))
            assert first == delay


def test_reset_clears_history():
    tde = TimeDelayEstimator(2, "central")
    drive(tde)
    tde.reset()
    assert drive(tde) == drive(TimeDelayEstimator(2, "central"))


def test_rejects_bad_arguments():
    with pytest.raises(ValueError, match="delay"):
        TimeDelayEstimator(0)
    with pytest.raises(ValueError, match="alignment"):
        TimeDelayEstimator(1, "forward")


def test_wrap_is_the_ring_modulo() -> None:
    """The ring's index arithmetic (a compare, not a division) is i % capacity over every index it takes."""
    for capacity in range(1, 7):
        for i in range(2 * capacity):
            assert tde.wrap(i, capacity) == i % capacity
