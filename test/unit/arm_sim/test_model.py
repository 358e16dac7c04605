"""arm_sim.model and the plant of any arm: one model vector for the closed form and a URDF's chain.

* the paper's arm read from ``urdf/two_link.urdf`` (the chain path) gives the closed form's
  M, C q' + G and the closed-form plant's run (to rounding);
* such a URDF is recognised as the closed form (its coefficients, the chain's numbers to 1e-12),
  one that is not (a centre of mass off the line, three joints) keeps the chain;
* the three-link toy arm's plant conserves energy unforced and is driven joint by joint;
* the chain's scaling by 1 + e is the model error of the closed form.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arm_sim import model
from arm_sim.plant import ArmPlant, PlantConfig, pack

pytest.importorskip("pinocchio", reason="pin (Pinocchio) reads the URDFs")

QUIET = {"enable_friction": False, "enable_disturbance": False, "enable_payload": False, "enable_backlash": False}


def test_the_two_link_urdf_is_the_closed_form() -> None:
    closed, chain = PlantConfig(), PlantConfig(model_urdf="two_link.urdf", model_closed_form=False)
    assert model.joints(closed) == model.joints(chain) == 2
    rng = np.random.default_rng(1)
    for factor in (1.0, 1.2):
        a, b = model.pack(closed, factor), model.pack(chain, factor)
        assert a[0] == model.CLOSED_FORM and b[0] == model.CHAIN
        for _ in range(50):
            q, v = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
            ma, ba, mb, bb = np.empty((2, 2)), np.empty(2), np.empty((2, 2)), np.empty(2)
            model.mass_and_bias(a, q, v, ma, ba, np.empty(model.work_size(a)))
            model.mass_and_bias(b, q, v, mb, bb, np.empty(model.work_size(b)))
            np.testing.assert_allclose(mb, ma, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(bb, ba, rtol=1e-12, atol=1e-13)
            r, xa, xb = rng.normal(size=2), np.empty(2), np.empty(2)
            model.solve(a, ma, r, xa, np.empty(model.work_size(a)))
            model.solve(b, mb, r, xb, np.empty(model.work_size(b)))
            np.testing.assert_allclose(xb, xa, rtol=1e-10)


@pytest.mark.parametrize("arm", [PlantConfig(), PlantConfig(model_urdf="two_link.urdf", model_closed_form=False),
                                 PlantConfig(model_urdf="ur5e.urdf")], ids=["closed form", "chain", "ur5e"])
def test_mass_bias_solved_is_mass_and_bias_then_solve(arm: PlantConfig) -> None:
    """The one call the sliding-mode laws make gives the numbers of the two calls, bit for bit, with
    the caller's scratch or without."""
    m, n = model.pack(arm, 1.1), model.joints(arm)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
        mass, bias, solved = np.empty((n, n)), np.empty(n), np.empty(n)
        work = np.empty(model.work_size(m))
        model.mass_and_bias(m, q, v, mass, bias, work)
        model.solve(m, mass, bias, solved, work)
        one = np.empty((n, n)), np.empty(n), np.empty(n)
        model.mass_bias_solved(m, q, v, *one, np.empty(model.work_size(m)))
        alone = np.empty((n, n)), np.empty(n), np.empty(n)  # no work array given: allocated per call
        model.mass_and_bias(m, q, v, alone[0], alone[1])
        model.solve(m, alone[0], alone[1], alone[2])
        for got, other, want in zip(one, alone, (mass, bias, solved), strict=True):
            assert np.array_equal(got, want) and np.array_equal(other, want)


def test_the_chain_plant_runs_the_paper_arm_as_the_closed_form_does() -> None:
    start = {"initial_position": (0.3, -0.2), "initial_velocity": (0.1, 0.4)}
    closed = ArmPlant(PlantConfig(**start))
    chain = ArmPlant(PlantConfig(model_urdf="two_link.urdf", model_closed_form=False, **start))
    assert chain.parameters.shape != closed.parameters.shape
    for k in range(2000):
        u = (2.0 * np.sin(k * 1e-3), -1.0 + np.cos(k * 2e-3))
        a, b = closed.step(u), chain.step(u)
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12)
    assert chain.applied == closed.applied


def test_a_urdf_of_the_closed_forms_shape_is_packed_as_it() -> None:
    table1 = PlantConfig().scaled(1.0).coefficients  # a, b, d, g1, g2 from the paper's Table 1
    urdf = PlantConfig(model_urdf="two_link.urdf")
    found = model.closed_form_of(urdf)
    assert found is not None
    np.testing.assert_allclose(found, table1, rtol=1e-12)
    packed = model.pack(urdf, 1.2)
    assert packed[0] == model.CLOSED_FORM and packed[1] == 2
    np.testing.assert_allclose(packed[model.HEADER:], 1.2 * found, rtol=0, atol=0)
    assert ArmPlant(urdf).parameters.shape == ArmPlant(PlantConfig()).parameters.shape
    assert model.closed_form_of(dataclasses.replace(urdf, model_closed_form=False)) is None
    assert model.closed_form_of(PlantConfig(model_urdf="three_link.urdf")) is None
    assert model.closed_form_of(PlantConfig()) is None  # no URDF: the closed form of the fields


def test_a_centre_of_mass_off_the_line_keeps_the_chain(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # Link 2's centre of mass 2 cm off its axis: M12 = d + b cos(q2 + phi), not the closed form's.
    text = (model.urdf_path("two_link.urdf")).read_text()
    assert text.count('<origin xyz="0.155 0 0"') >= 1
    moved = tmp_path / "offset.urdf"
    moved.write_text(text.replace('<origin xyz="0.155 0 0"', '<origin xyz="0.155 0 0.02"', 1))
    arm = PlantConfig(model_urdf=str(moved))
    assert model.closed_form_of(arm) is None
    assert model.pack(arm)[0] == model.CHAIN


def test_the_three_link_plant_conserves_energy_unforced() -> None:
    plant = ArmPlant(PlantConfig(model_urdf="three_link.urdf", initial_position=(0.4, -0.3, 0.8),
                                 initial_velocity=(0.0, 1.0, -1.0), **QUIET))
    assert plant.joints == 3 and plant.x.shape == (6,)
    e0 = plant.energy()
    for _ in range(5000):
        plant.step((0.0, 0.0, 0.0))
    assert abs(plant.energy() - e0) <= 1e-8 * abs(e0)
    assert len(plant.state) == 6 and plant.state != (0.4, -0.3, 0.8, 0.0, 1.0, -1.0)


def test_three_joints_feel_their_own_torque_and_noise() -> None:
    config = PlantConfig(model_urdf="three_link.urdf", disturbance_bound=(0.0, 0.0, 0.5), payload_amplitude=(0.0,) * 3,
                         payload_torque=(0.0,) * 3, **{k: v for k, v in QUIET.items() if k != "enable_disturbance"})
    noisy, calm = ArmPlant(config), ArmPlant(dataclasses.replace(config, enable_disturbance=False))
    draws = noisy.disturbance.draw(1000)
    assert draws.shape == (1000, 3) and not draws[:, :2].any() and np.abs(draws[:, 2]).max() > 0.4
    pushed = ArmPlant(dataclasses.replace(config, enable_disturbance=False))
    for _ in range(100):
        noisy.step((0.0, 0.0, 0.0))
        calm.step((0.0, 0.0, 0.0))
        pushed.step((0.0, 0.0, 0.2))
    assert noisy.state != calm.state
    # A torque on joint 3 alone turns joint 3 most (q3'' > 0), the others by the coupling only.
    dq = np.array(pushed.state[:3]) - np.array(calm.state[:3])
    assert dq[2] > 0 and abs(dq[2]) > abs(dq[0]) and abs(dq[2]) > abs(dq[1])
    assert pack(config)[5] == 3  # P_JOINTS


def test_a_default_rest_state_fits_any_arm_but_other_lengths_are_refused() -> None:
    config = PlantConfig(model_urdf="three_link.urdf", disturbance_bound=(0.01,) * 3, payload_amplitude=(0.5, 0.3, 0.1),
                         payload_torque=(1.0, 0.5, 0.2))
    config.validate()
    assert config.start() == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="parameter 'initial_position': got 2 values"):
        dataclasses.replace(config, initial_position=(0.1, 0.2)).validate()
    with pytest.raises(ValueError, match=r"parameter 'model_urdf': got 'nosuch.urdf': no such file"):
        PlantConfig(model_urdf="nosuch.urdf").validate()
