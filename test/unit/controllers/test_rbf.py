"""arm_controller.controllers.blocks.rbf: Gaussian hidden layer (Eq. 18), output (Eq. 35), adaptive law (Eq. 52)."""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.controllers.blocks.rbf import RadialBasisNetwork, grid_centres

rng = np.random.default_rng(42)
CENTRES = rng.uniform(-1, 1, size=(7, 4))


def make(width: float = 0.8, lam: float = 1.0, phi: float = 1.0) -> RadialBasisNetwork:
    return RadialBasisNetwork(CENTRES.tolist(), width, lam, phi)


@pytest.mark.parametrize("width", [0.3, 1.0, 2.5])
def test_hidden_matches_numpy(width):
    net = make(width)
    for x in rng.normal(size=(20, 4)):
        expected = np.exp(-np.sum((x - CENTRES) ** 2, axis=1) / (2 * width**2))
        # exp amplifies the rounding of its argument: rel. error ~ |arg| eps, |arg| up to ~100.
        np.testing.assert_allclose(net.hidden(x.tolist()), expected, rtol=1e-12)


def test_hidden_is_one_at_a_centre_and_decays():
    net = make(1.0)
    mu = net.hidden(CENTRES[3].tolist())
    assert mu[3] == 1.0
    far = net.hidden([100.0] * 4)
    assert max(far) == 0.0


def test_output_is_w_transpose_mu():
    net = make()
    w = rng.normal(size=(7, 2))
    net.weights = w.tolist()
    mu = rng.uniform(size=7)
    np.testing.assert_allclose(net.output(mu.tolist()), w.T @ mu, rtol=1e-14)


@pytest.mark.parametrize(("lam", "phi"), [(1.0, 1.0), (2.5, 0.3), (0.0, 1.0), (1.0, 0.0)])
def test_adapt_is_one_euler_step_of_eq_52(lam, phi):
    net = make(0.9, lam, phi)
    w = rng.normal(size=(7, 2))
    net.weights = w.tolist()
    mu = np.array(net.hidden(rng.normal(size=4).tolist()))
    o2s = np.array([0.7, -1.9])  # O2 s, element-wise per joint
    dt = 1e-4
    net.adapt(mu.tolist(), (float(o2s[0]), float(o2s[1])), dt)
    expected = w + dt * (lam * np.outer(mu, o2s) - phi * w)  # W + dt (Lambda mu (O2 s)^T - phi W)
    np.testing.assert_allclose(np.array(net.weights), expected, rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(net.flat_weights(), expected.ravel(), rtol=1e-14, atol=1e-17)
    assert net.weight_norm() == pytest.approx(float(np.linalg.norm(expected)), rel=1e-13)


def test_adapt_converges_to_the_equilibrium_of_eq_52():
    # With constant mu and O2 s, W' = lam mu (O2 s)^T - phi W has the fixed point lam/phi mu (O2 s)^T.
    lam, phi = 2.0, 4.0
    net = make(1.0, lam, phi)
    mu = np.array(net.hidden([0.1, 0.2, -0.3, 0.0]))
    o2s = (0.5, -0.25)
    for _ in range(5000):
        net.adapt(mu.tolist(), o2s, 1e-3)  # 5 s = 20 time constants of 1/phi
    np.testing.assert_allclose(np.array(net.weights), lam / phi * np.outer(mu, o2s), rtol=1e-7)


def test_reset_zeroes_weights():
    net = make()
    net.adapt([1.0] * 7, (1.0, 1.0), 0.1)
    assert net.weight_norm() > 0
    net.reset()
    assert net.flat_weights() == [0.0] * 14
    assert net.nodes == 7


def test_grid_centres():
    assert grid_centres([-1.0, 0.5], 3) == [(-1.0, -1.0, -1.0), (0.5, 0.5, 0.5)]


def test_rejects_bad_arguments():
    with pytest.raises(ValueError, match="centres"):
        RadialBasisNetwork([], 1.0)
    with pytest.raises(ValueError, match="centres"):
        RadialBasisNetwork([(0.0, 1.0), (0.0,)], 1.0)
    with pytest.raises(ValueError, match="width"):
        RadialBasisNetwork([(0.0,)], 0.0)
