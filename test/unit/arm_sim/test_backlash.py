"""arm_sim.backlash: the play operator of Eq. 12 on hand-made input sequences."""

from __future__ import annotations

import numpy as np
import pytest

from arm_sim.backlash import Backlash

B = 0.1  # the paper's band width
HALF = B / 2


def run(backlash: Backlash, u1, u2=None) -> np.ndarray:
    u2 = np.zeros(len(u1)) if u2 is None else u2
    return np.array([backlash((float(a), float(b))) for a, b in zip(u1, u2, strict=True)])


def test_dead_band_wiggle_leaves_output_unchanged():
    bl = Backlash(B)
    # Engage: a ramp to 1.0 leaves the output at 1.0 - b/2.
    run(bl, np.linspace(0.0, 1.0, 101))
    held = bl.output[0]
    assert held == pytest.approx(1.0 - HALF)
    # Wiggle inside [V - b/2, V + b/2]: the gear teeth do not touch, V holds.
    wiggle = held + 0.999 * HALF * np.sin(np.linspace(0.0, 20.0, 400))
    out = run(bl, wiggle)
    np.testing.assert_array_equal(out[:, 0], held)


def test_follows_a_ramp_with_lag_half_band():
    bl = Backlash(B)
    u = np.arange(0.0, 1.0, 0.01)
    out = run(bl, u, -u)
    # The first b/2 of travel takes up the play (output 0), then V = U - b/2 (and U + b/2 down).
    expected_up = np.maximum(u - HALF, 0.0)
    expected_down = np.minimum(-u + HALF, 0.0)
    np.testing.assert_allclose(out[:, 0], expected_up, atol=1e-15)
    np.testing.assert_allclose(out[:, 1], expected_down, atol=1e-15)
    assert np.all(out[u > HALF + 1e-9, 0] > 0.0)


def test_reversal_crosses_the_band_before_following():
    bl = Backlash(B)
    up = np.linspace(0.0, 1.0, 11)  # 0, 0.1, ..., 1.0 -> V = 0.95 at the top
    run(bl, up)
    assert bl.output[0] == pytest.approx(0.95)
    # Going down, V stays at 0.95 while U is in [0.9, 1.0], then follows U + b/2.
    down = [0.98, 0.95, 0.91, 0.9, 0.89, 0.8, 0.5]
    out = run(bl, down)[:, 0]
    np.testing.assert_allclose(out, [0.95, 0.95, 0.95, 0.95, 0.94, 0.85, 0.55], atol=1e-12)
    # And back up: the full band b must be crossed again.
    back = [0.55, 0.6, 0.65, 0.7]
    np.testing.assert_allclose(run(bl, back)[:, 0], [0.55, 0.55, 0.6, 0.65], atol=1e-12)


def test_hold_keeps_output():
    bl = Backlash(B)
    run(bl, [0.0, 0.3, 0.6])
    out = run(bl, [0.6] * 50)
    np.testing.assert_allclose(out[:, 0], 0.55, atol=1e-15)


def test_width_zero_is_identity():
    rng = np.random.default_rng(0)
    u1, u2 = rng.normal(size=200), rng.normal(size=200)
    out = run(Backlash(0.0), u1, u2)
    np.testing.assert_array_equal(out[:, 0], u1)
    np.testing.assert_array_equal(out[:, 1], u2)


def test_output_always_within_half_band_and_matches_recurrence():
    rng = np.random.default_rng(3)
    u = np.cumsum(rng.normal(scale=0.03, size=(2000, 2)), axis=0)
    bl = Backlash(B)
    out = run(bl, u[:, 0], u[:, 1])
    assert np.all(np.abs(out - u) <= HALF + 1e-15)
    # The output moves only when the input is pressing on an edge of the band.
    moved = np.abs(np.diff(out, axis=0)) > 0
    on_edge = np.isclose(np.abs(out[1:] - u[1:]), HALF, atol=1e-12)
    assert np.all(on_edge[moved])


def test_reset_and_initial():
    bl = Backlash(B, initial=0.2)
    assert bl((0.2, 0.2)) == (0.2, 0.2)
    bl((1.0, -1.0))
    bl.reset()
    assert bl.output.tolist() == [0.2, 0.2]
    with pytest.raises(ValueError, match="width"):
        Backlash(-0.1)
