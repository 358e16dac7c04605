"""Physics of arm_sim.dynamics and of the RK4 integration in arm_sim.plant.

Every reference value is computed independently: the Spong formulas written out here
from the parameters, finite differences of M(q) and P(q), Euler-Lagrange, energy and
work balances, and the convergence order of RK4 against a fine-step solution.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from arm_sim.dynamics import (
    ArmParameters,
    coriolis,
    gravity,
    kinetic_energy,
    mass_matrix,
    solve2,
)
from arm_sim.plant import ArmPlant, PlantConfig

RNG_SEED = 20220927
OFF = {
    "enable_model_error": False,
    "enable_friction": False,
    "enable_disturbance": False,
    "enable_payload": False,
    "enable_backlash": False,
}
MODELS = {"nominal": 1.0, "true": 1.2}


@pytest.fixture(params=sorted(MODELS))
def model(request):
    return ArmParameters().scaled(MODELS[request.param])


def spong(p: ArmParameters, q, v, k: float = 1.0):
    """M, C, G written out from docs/paper-conventions.md (not from the module's coefficients)."""
    q1, q2 = q
    v1, v2 = v
    m11 = p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2 + 2 * p.l1 * p.lc2 * math.cos(q2)) + p.i1 + p.i2
    m12 = p.m2 * (p.lc2**2 + p.l1 * p.lc2 * math.cos(q2)) + p.i2
    m22 = p.m2 * p.lc2**2 + p.i2
    h = p.m2 * p.l1 * p.lc2 * math.sin(q2)
    c = h * np.array([[-v2, -(v1 + v2)], [v1, 0.0]])
    g = np.array([
        (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * math.cos(q1) + p.m2 * p.lc2 * p.g * math.cos(q1 + q2),
        p.m2 * p.lc2 * p.g * math.cos(q1 + q2),
    ])
    return k * np.array([[m11, m12], [m12, m22]]), k * c, k * g


def random_states(n: int, seed: int = RNG_SEED):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-math.pi, math.pi, 2), rng.uniform(-3.0, 3.0, 2)) for _ in range(n)]


def mdot_fd(model, q, v, eps: float = 1e-6):
    """dM/dt along (q, q') by a central difference of mass_matrix: independent of coriolis."""
    q, v = np.asarray(q), np.asarray(v)
    return (mass_matrix(model, q + eps * v) - mass_matrix(model, q - eps * v)) / (2 * eps)


# --- M, C, G -----------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1.0, 1.2])
def test_matrices_match_the_spong_formulas(k):
    p = ArmParameters()
    model = p.scaled(k)
    for q, v in random_states(50):
        m, c, g = spong(p, q, v, k)
        np.testing.assert_allclose(mass_matrix(model, q), m, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(coriolis(model, q, v), c, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(gravity(model, q), g, rtol=1e-13, atol=1e-14)


def test_mass_matrix_symmetric_positive_definite_over_q2(model):
    for q2 in np.linspace(-2 * math.pi, 2 * math.pi, 721):
        for q1 in (-1.0, 0.0, 2.5):  # M does not depend on q1; check that too
            m = mass_matrix(model, (q1, q2))
            assert m[0, 1] == m[1, 0]
            eig = np.linalg.eigvalsh(m)
            assert eig.min() > 1e-3, (q2, eig)
            np.testing.assert_allclose(m, mass_matrix(model, (0.0, q2)), rtol=0, atol=0)


def test_mdot_minus_2c_is_skew_symmetric(model):
    for q, v in random_states(100):
        n = mdot_fd(model, q, v) - 2.0 * coriolis(model, q, v)
        # Finite-difference error ~ eps^2 |M'''| ~ 1e-12; the entries themselves are O(1).
        np.testing.assert_allclose(n + n.T, 0.0, atol=1e-8)
        x = np.random.default_rng(1).normal(size=2)
        assert abs(x @ n @ x) < 1e-8


def test_mdot_minus_2c_is_not_trivially_zero(model):
    # Guard against a vacuous skew test: the skew part must be visibly non-zero somewhere.
    q, v = np.array([0.3, 1.1]), np.array([1.5, -2.0])
    n = mdot_fd(model, q, v) - 2.0 * coriolis(model, q, v)
    assert abs(n[0, 1]) > 1e-2


def test_coriolis_vector_from_euler_lagrange(model):
    """C q' = M' q' - 1/2 d/dq (q'^T M(q) q'), both sides by finite differences of M only."""
    eps = 1e-6
    for q, v in random_states(40, seed=7):
        grad = np.array([
            (kinetic_energy(model, q + eps * e, v) - kinetic_energy(model, q - eps * e, v)) / (2 * eps)
            for e in np.eye(2)
        ])
        expected = mdot_fd(model, q, v) @ v - grad
        np.testing.assert_allclose(coriolis(model, q, v) @ v, expected, atol=1e-8)


def test_terms_match_numpy_functions(model):
    for q, v in random_states(100, seed=3):
        m11, m12, m22, n1, n2 = model.terms(*q, *v)
        np.testing.assert_allclose([[m11, m12], [m12, m22]], mass_matrix(model, q), rtol=1e-14)
        expected = coriolis(model, q, v) @ v + gravity(model, q)
        np.testing.assert_allclose([n1, n2], expected, rtol=1e-12, atol=1e-12)


def test_gravity_is_gradient_of_potential_energy(model):
    eps = 1e-6
    for q, _ in random_states(100, seed=5):
        grad = [
            (model.potential_energy(*(q + eps * e)) - model.potential_energy(*(q - eps * e))) / (2 * eps)
            for e in np.eye(2)
        ]
        np.testing.assert_allclose(gravity(model, q), grad, rtol=1e-7, atol=1e-8)


def test_solve2_matches_numpy():
    rng = np.random.default_rng(11)
    for _ in range(50):
        a = rng.normal(size=(2, 2))
        m = a @ a.T + 0.1 * np.eye(2)
        r = rng.normal(size=2)
        np.testing.assert_allclose(solve2(m[0, 0], m[0, 1], m[1, 1], *r), np.linalg.solve(m, r), rtol=1e-10)


# --- energy and work balances of the plant ------------------------------------------------


def conservative(**extra) -> PlantConfig:
    return PlantConfig(**{**OFF, **extra}, initial_position=(0.3, 0.5), initial_velocity=(1.0, -0.5))


@pytest.mark.parametrize("model_error", [False, True])
def test_energy_conserved_without_losses(model_error):
    plant = ArmPlant(conservative(enable_model_error=model_error))
    e0 = plant.energy()
    kinetic0 = kinetic_energy(plant.model, plant.state[:2], plant.state[2:])
    assert kinetic0 > 0.1  # the arm really moves: the test is not vacuous
    moved = 0.0
    for _ in range(10_000):  # 1 s at dt = 1e-4
        q_before = plant.state[:2]
        plant.step((0.0, 0.0))
        moved += abs(plant.state[0] - q_before[0]) + abs(plant.state[1] - q_before[1])
    assert moved > 0.5
    assert abs(plant.energy() - e0) <= 1e-8 * abs(e0)


def test_energy_matches_kinetic_plus_potential():
    plant = ArmPlant(conservative(enable_model_error=True))
    q, v = plant.state[:2], plant.state[2:]
    m, _, _ = spong(ArmParameters(), q, v, 1.2)
    p = ArmParameters()
    # Heights of the two centres of mass above the shoulder, q1 from the horizontal.
    y1 = p.lc1 * math.sin(q[0])
    y2 = p.l1 * math.sin(q[0]) + p.lc2 * math.sin(q[0] + q[1])
    potential = 1.2 * p.g * (p.m1 * y1 + p.m2 * y2)
    assert plant.energy() == pytest.approx(0.5 * np.asarray(v) @ m @ np.asarray(v) + potential, rel=1e-13)


def _simpson(y: np.ndarray, h: float) -> float:
    assert len(y) % 2 == 1
    return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))


def test_viscous_friction_dissipates_exactly_b_qdot_squared():
    b = 0.3
    plant = ArmPlant(conservative(enable_friction=True, viscous_friction=b, coulomb_friction=0.0))
    e0 = plant.energy()
    power = []
    energies = [e0]
    for _ in range(10_000):
        v1, v2 = plant.state[2:]
        power.append(b * (v1 * v1 + v2 * v2))
        plant.step((0.0, 0.0))
        energies.append(plant.energy())
    v1, v2 = plant.state[2:]
    power.append(b * (v1 * v1 + v2 * v2))
    dissipated = _simpson(np.array(power), plant.dt)
    de = plant.energy() - e0
    assert de < -0.05  # energy really decreases, by a visible amount
    assert np.all(np.diff(energies) <= 1e-12)  # and never increases on the way
    assert de == pytest.approx(-dissipated, rel=1e-7)


def test_constant_torque_work_balance():
    tau = np.array([1.5, -0.4])
    plant = ArmPlant(conservative())
    e0 = plant.energy()
    q0 = np.array(plant.state[:2])
    power = []
    for _ in range(10_000):
        power.append(float(tau @ np.array(plant.state[2:])))
        plant.step((float(tau[0]), float(tau[1])))
    power.append(float(tau @ np.array(plant.state[2:])))
    work_quadrature = _simpson(np.array(power), plant.dt)
    work_exact = float(tau @ (np.array(plant.state[:2]) - q0))  # constant tau: W = tau . dq
    de = plant.energy() - e0
    assert abs(work_exact) > 0.05
    assert de == pytest.approx(work_exact, rel=1e-8)
    assert de == pytest.approx(work_quadrature, rel=1e-7)


# --- RK4 order ----------------------------------------------------------------------------


def _final_state(dt: float, duration: float = 1.0) -> np.ndarray:
    cfg = dataclasses.replace(conservative(enable_model_error=True), dt=dt)
    plant = ArmPlant(cfg)
    for _ in range(round(duration / dt)):
        plant.step((0.3, -0.2))
    return np.array(plant.state)


def test_rk4_is_fourth_order():
    reference = _final_state(1e-4)
    errors = [float(np.abs(_final_state(h) - reference).max()) for h in (0.01, 0.005, 0.0025)]
    assert errors[0] > 1e-10  # well above the reference's own error and round-off
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    for r in ratios:
        assert 12.0 < r < 20.0, (errors, ratios)
        assert math.log2(r) == pytest.approx(4.0, abs=0.4)
