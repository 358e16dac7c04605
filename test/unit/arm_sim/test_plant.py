"""arm_sim.plant: the enhanced model (Eq. 26), its switches, the disturbance, divergence."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from arm_sim.disturbance import UniformDisturbance
from arm_sim.dynamics import ArmParameters, coriolis, gravity, mass_matrix
from arm_sim.plant import ArmPlant, PlantConfig, SimulationDiverged

OFF = {
    "enable_model_error": False,
    "enable_friction": False,
    "enable_disturbance": False,
    "enable_payload": False,
    "enable_backlash": False,
}
NOMINAL = ArmParameters().scaled(1.0)
STATE = (0.4, -0.7, 1.3, -0.9)


def numpy_acceleration(cfg: PlantConfig, t: float, x, tau) -> np.ndarray:
    """q'' from Eq. 26 assembled with numpy from the nominal matrices and the config."""
    q, v = np.array(x[:2]), np.array(x[2:])
    k = 1.0 + cfg.model_error if cfg.enable_model_error else 1.0
    m = k * mass_matrix(NOMINAL, q)
    rhs = np.array(tau, dtype=float) - k * (coriolis(NOMINAL, q, v) @ v + gravity(NOMINAL, q))
    if cfg.enable_friction:
        rhs -= cfg.viscous_friction * v + cfg.coulomb_friction * np.sign(v)
    if cfg.enable_payload:
        rhs -= cfg.payload_scale * np.array(cfg.payload_amplitude) * math.sin(cfg.payload_frequency * t)
    return np.linalg.solve(m, rhs)


# --- the model of Eq. 26 ------------------------------------------------------------------


def test_model_error_scales_m_c_g_by_1_2():
    true = ArmPlant(PlantConfig()).model
    nominal = ArmPlant(PlantConfig(enable_model_error=False)).model
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        # Tolerances: relative to the largest entry (M12 nearly cancels near q2 = +-2.1).
        np.testing.assert_allclose(mass_matrix(true, q), 1.2 * mass_matrix(nominal, q), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(coriolis(true, q, v), 1.2 * coriolis(nominal, q, v), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(gravity(true, q), 1.2 * gravity(nominal, q), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(mass_matrix(nominal, q), mass_matrix(NOMINAL, q), rtol=0)


@pytest.mark.parametrize("flags", [
    {},
    {"enable_model_error": True},
    {"enable_friction": True},
    {"enable_payload": True},
    {"enable_model_error": True, "enable_friction": True, "enable_payload": True, "model_error": 0.5},
])
def test_acceleration_is_eq_26(flags):
    cfg = PlantConfig(**{**OFF, **flags})
    plant = ArmPlant(cfg)
    for t, x, tau in [(0.0, STATE, (0.2, -0.1)), (1.3, (1.0, 0.2, -0.4, 0.0), (3.0, 1.0)), (2.0, STATE, (0, 0))]:
        np.testing.assert_allclose(plant.acceleration(t, x, *tau), numpy_acceleration(cfg, t, x, tau),
                                   rtol=1e-12, atol=1e-12)


def test_friction_sign_zero_has_no_coulomb():
    cfg = PlantConfig(**{**OFF, "enable_friction": True})
    plant = ArmPlant(cfg)
    x = (0.1, 0.2, 0.0, 0.0)
    off = ArmPlant(PlantConfig(**OFF))
    np.testing.assert_allclose(plant.acceleration(0.0, x, 1.0, 1.0), off.acceleration(0.0, x, 1.0, 1.0), rtol=0)


def test_payload_flag_adds_minus_m_inverse_up():
    on = ArmPlant(PlantConfig(**{**OFF, "enable_payload": True}))
    off = ArmPlant(PlantConfig(**OFF))
    t = 1.1
    diff = np.array(on.acceleration(t, STATE, 0.5, 0.5)) - np.array(off.acceleration(t, STATE, 0.5, 0.5))
    up = np.array([0.5 * math.sin(t), 0.3 * math.sin(t)])  # the paper's payload
    np.testing.assert_allclose(diff, -np.linalg.solve(mass_matrix(NOMINAL, STATE[:2]), up), rtol=1e-10)
    # At t = 0 the payload is zero.
    np.testing.assert_allclose(on.acceleration(0.0, STATE, 0.5, 0.5), off.acceleration(0.0, STATE, 0.5, 0.5))


def test_disturbance_flag():
    on = ArmPlant(PlantConfig(**{**OFF, "enable_disturbance": True}))
    off = ArmPlant(PlantConfig(**OFF))
    samples_on = np.array([on.disturbance.next() for _ in range(1000)])
    samples_off = np.array([off.disturbance.next() for _ in range(1000)])
    assert np.all(samples_off == 0.0)
    assert np.all(np.abs(samples_on) <= 0.01)
    assert np.abs(samples_on).max() > 0.009  # uses (nearly) the whole band
    on.reset()
    off.reset()
    assert on.step((0.0, 0.0)) != off.step((0.0, 0.0))


def numpy_rk4_step(cfg: PlantConfig, t: float, x, tau, h: float) -> np.ndarray:
    def f(tt, xx):
        return np.concatenate([xx[2:], numpy_acceleration(cfg, tt, xx, tau)])

    x = np.asarray(x, dtype=float)
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_step_is_rk4_with_held_command_minus_disturbance_and_backlash():
    cfg = PlantConfig(initial_position=STATE[:2], initial_velocity=STATE[2:], dt=1e-3, seed=4)
    plant = ArmPlant(cfg)
    noise = UniformDisturbance(cfg.disturbance_bound, cfg.seed)
    v_prev = np.zeros(2)
    x = np.array(STATE)
    for k, u in enumerate([(1.0, -1.0), (1.02, -0.99), (0.5, 0.2)]):
        v = np.maximum(np.array(u) - 0.05, np.minimum(np.array(u) + 0.05, v_prev))  # Eq. 12, b = 0.1
        d = np.array(noise.next())
        x = numpy_rk4_step(cfg, k * cfg.dt, x, v - d, cfg.dt)
        np.testing.assert_allclose(plant.step(u), x, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(plant.applied, v, rtol=0, atol=1e-15)
        v_prev = v
    assert plant.time == pytest.approx(3 * cfg.dt)
    assert plant.stamp_ns == 3_000_000


def test_reset_restores_initial_state_backlash_and_noise():
    plant = ArmPlant(PlantConfig(initial_position=(0.1, 0.2)))
    first = [plant.step((1.0, 2.0)) for _ in range(5)]
    plant.reset()
    assert plant.state == (0.1, 0.2, 0.0, 0.0)
    assert plant.step_index == 0
    assert [plant.step((1.0, 2.0)) for _ in range(5)] == first


# --- disturbance --------------------------------------------------------------------------


def draws(d: UniformDisturbance, n: int) -> np.ndarray:
    return np.array([d.next() for _ in range(n)])


def test_disturbance_same_seed_same_sequence():
    a = draws(UniformDisturbance((0.01, 0.01), 3), 20_000)  # crosses a block boundary (8192)
    b = draws(UniformDisturbance((0.01, 0.01), 3), 20_000)
    np.testing.assert_array_equal(a, b)


def test_disturbance_different_seed_different_sequence():
    a = draws(UniformDisturbance((0.01, 0.01), 3), 100)
    b = draws(UniformDisturbance((0.01, 0.01), 4), 100)
    assert np.all(a != b)


def test_disturbance_bound_and_distribution():
    bound = (0.01, 0.03)
    x = draws(UniformDisturbance(bound, 0), 20_000)
    assert np.all(np.abs(x) <= np.array(bound))
    # Uniform on [-b, b]: mean 0, std b / sqrt(3); 20 000 samples give ~1 % accuracy.
    assert np.all(np.abs(x.mean(axis=0)) < 4 * np.array(bound) / math.sqrt(3 * 20_000))
    np.testing.assert_allclose(x.std(axis=0), np.array(bound) / math.sqrt(3), rtol=0.03)
    # White: lag-1 autocorrelation ~ 0 (std 1/sqrt(N) = 0.007).
    for j in range(2):
        assert abs(np.corrcoef(x[:-1, j], x[1:, j])[0, 1]) < 0.03
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.03


def test_disturbance_independent_of_block_size():
    small = draws(UniformDisturbance((0.01, 0.02), 9, block=7), 100)
    large = draws(UniformDisturbance((0.01, 0.02), 9, block=8192), 100)
    np.testing.assert_array_equal(small, large)


def test_disturbance_reset_replays():
    d = UniformDisturbance((0.01, 0.01), 5, block=16)
    a = draws(d, 50)
    d.reset()
    np.testing.assert_array_equal(draws(d, 50), a)


def test_disturbance_rejects_negative_bound():
    with pytest.raises(ValueError, match="bound"):
        UniformDisturbance((-0.1, 0.0), 0)


# --- divergence ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", [
    (math.nan, 0.0),
    (0.0, math.nan),
    (math.inf, 0.0),
    (-math.inf, 0.0),
    (1e300, 0.0),
    (1e308, 0.0),  # finite, but an RK4 stage overflows to inf (math.cos(inf) is a ValueError)
    (1e200, -1e200),
])
@pytest.mark.parametrize("flags", [{}, OFF])
def test_non_finite_or_huge_command_raises_simulation_diverged(command, flags):
    plant = ArmPlant(PlantConfig(**flags))
    before = plant.state
    with pytest.raises(SimulationDiverged, match=r"non-finite at t = 0\.0001 s"):
        plant.step(command)
    assert plant.state == before  # the bad state is not committed
    assert plant.step_index == 0


def test_divergence_reports_the_time_of_the_failing_step():
    plant = ArmPlant(PlantConfig(**OFF))
    for _ in range(7):
        plant.step((0.1, 0.1))
    with pytest.raises(SimulationDiverged, match=r"t = 0\.0008 s"):
        plant.step((math.nan, 0.0))


def test_dt_must_be_whole_nanoseconds():
    from arm_sim.params import ConfigError, parse

    with pytest.raises(ConfigError, match="dt"):
        parse(PlantConfig, {"dt": 1.00000005e-4})
    assert parse(PlantConfig, {"dt": 2.5e-4}).dt_ns == 250_000
    assert dataclasses.replace(PlantConfig(), duration=1.0).steps == 10_000
