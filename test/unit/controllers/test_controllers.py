"""The four control laws: hand-computed steps, the law of Eq. 45 term by term, tracking.

Reference values come from numpy and arm_sim.dynamics (mass_matrix, coriolis, gravity),
not from the controllers' own scalar code.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.paper import paper_rmse
from arm_controller.controllers import ControlOutput, registry
from arm_controller.controllers.blocks.measurement import BackwardDifference
from arm_controller.controllers.config import (
    NFTSMCConfig,
    NFTSMCTDEConfig,
    PIDConfig,
    ProposedConfig,
)
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.trajectories import ReferenceSample, make_reference
from arm_sim.dynamics import ArmParameters, coriolis, gravity, mass_matrix
from arm_sim.params import ConfigError
from arm_sim.plant import ArmPlant, PlantConfig

CONFIG_CLASSES = {name: registry.config_class(name) for name in ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")}
M0 = ArmParameters().scaled(1.0)
DT_NS = 100_000
DT = 1e-4
SMC_TYPES = ("nftsmc", "nftsmc_tde", "nftsmc_arbnn")
NOMINAL = PlantConfig(
    duration=2.0,
    enable_model_error=False,
    enable_friction=False,
    enable_disturbance=False,
    enable_payload=False,
    enable_backlash=False,
)


class Step:
    """A ControlOutput with its terms as attributes (``out.u_eq``), as the law names them."""

    def __init__(self, out: ControlOutput, names: tuple[str, ...]) -> None:
        self.out = out
        self.effort, self.dt, self.velocity = out.effort, out.dt, out.velocity
        for i, name in enumerate(names):
            setattr(self, name, out.terms[2 * i:2 * i + 2])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Step) and self.out == other.out

    def __hash__(self) -> int:
        return hash(self.out)


class Law:
    """A law from the registry whose steps are :class:`Step` (every other attribute: the law's)."""

    def __init__(self, config) -> None:
        self.law = registry.make_controller(config)

    def step(self, stamp_ns, position, reference) -> Step:
        return Step(self.law.step(stamp_ns, position, reference), self.law.term_names)

    def nn_weights(self) -> list[float]:
        return self.law.weights()

    def __getattr__(self, name: str):
        return getattr(self.law, name)


make_controller = Law


def ref(qd, vd, ad) -> ReferenceSample:
    return ReferenceSample(tuple(map(float, qd)), tuple(map(float, vd)), tuple(map(float, ad)))


def signed_power(x, a):
    return np.sign(x) * np.abs(x) ** a


# --- PID ---------------------------------------------------------------------------------


@pytest.mark.parametrize("initial_velocity", ["zero", "reference"])
def test_pid_first_steps_by_hand(initial_velocity):
    cfg = PIDConfig(kp=(100.0, 80.0), ki=(50.0, 40.0), kd=(100.0, 90.0), initial_velocity=initial_velocity)
    pid = make_controller(cfg)
    kp, ki, kd = (np.array(g) for g in (cfg.kp, cfg.ki, cfg.kd))
    positions = [np.array([0.01, -0.02]), np.array([0.0105, -0.0195]), np.array([0.0108, -0.0199]),
                 np.array([0.0111, -0.0200])]
    refs = [ref([0.0, 0.0], [0.3, -0.1], [0, 0]), ref([0.00003, -0.00001], [0.31, -0.11], [0, 0]),
            ref([0.00006, -0.00002], [0.32, -0.12], [0, 0]), ref([0.00009, -0.00003], [0.33, -0.13], [0, 0])]
    integral = np.zeros(2)
    prev = None
    for k, (q, r) in enumerate(zip(positions, refs, strict=True)):
        out = pid.step(k * DT_NS, (float(q[0]), float(q[1])), r)
        if prev is None:
            dt = 0.0
            v = np.array(r.velocity) if initial_velocity == "reference" else np.zeros(2)
        else:
            dt = DT
            v = (q - prev) / DT
        e = q - np.array(r.position)
        integral = integral + e * dt
        u = -(kp * e + ki * integral + kd * (v - np.array(r.velocity)))
        np.testing.assert_allclose(out.effort, u, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out.velocity, v, rtol=1e-9)
        assert out.dt == pytest.approx(dt)
        assert out.u_eq == out.effort
        assert out.u_nn == out.u_tde == out.u_r == out.sliding_surface == (0.0, 0.0)
        prev = q
    assert pid.nn_weights() == []


def test_pid_reset_forgets_integral_and_history():
    pid = make_controller(PIDConfig())
    r = ref([0, 0], [0, 0], [0, 0])
    first = [pid.step(k * DT_NS, (0.01 * k, 0.02), r).effort for k in range(5)]
    pid.reset()
    assert [pid.step(k * DT_NS, (0.01 * k, 0.02), r).effort for k in range(5)] == first


# --- the sliding-mode law ----------------------------------------------------------------


@pytest.mark.parametrize("ctype", SMC_TYPES)
def test_zero_error_gives_inverse_dynamics(ctype):
    """e = e' = 0: s = 0, no switching, no estimates yet: U = M0 qd'' + C0 q' + G0."""
    cfg = CONFIG_CLASSES[ctype](initial_velocity="reference")
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, v, a = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.uniform(-5, 5, 2)
        controller = make_controller(cfg)
        out = controller.step(0, (float(q[0]), float(q[1])), ref(q, v, a))
        expected = mass_matrix(M0, q) @ a + coriolis(M0, q, v) @ v + gravity(M0, q)
        assert out.sliding_surface == (0.0, 0.0)
        np.testing.assert_allclose(out.effort, expected, rtol=1e-12, atol=1e-12)
        assert out.u_r == (0.0, 0.0)


def _prime(controller, q0, r0):
    controller.step(0, (float(q0[0]), float(q0[1])), r0)


@pytest.mark.parametrize("ctype", SMC_TYPES)
@pytest.mark.parametrize("switching", ["sign", "saturation"])
def test_law_term_by_term(ctype, switching):
    """The second step of each SMC law against Eqs. 28-33/45 evaluated with numpy."""
    cfg = CONFIG_CLASSES[ctype](switching=switching, boundary_layer=0.05)
    controller = make_controller(cfg)
    q0, q1 = np.array([0.20, -0.40]), np.array([0.2001, -0.39985])
    r0 = ref([0.19, -0.41], [0.5, 0.4], [0.1, -0.2])
    r1 = ref([0.1901, -0.4099], [0.6, 1.9], [-1.3, 0.7])
    _prime(controller, q0, r0)
    out = controller.step(DT_NS, (float(q1[0]), float(q1[1])), r1)

    v = (q1 - q0) / DT
    e, ed = q1 - np.array(r1.position), v - np.array(r1.velocity)
    c1, c2, alpha, ratio = np.array(cfg.c1), np.array(cfg.c2), cfg.alpha, cfg.p / cfg.l
    s = e + c1 * signed_power(e, alpha) + c2 * signed_power(ed, ratio)
    o1 = alpha * c1 * np.abs(e) ** (alpha - 1)
    o2 = ratio * c2 * np.abs(ed) ** (ratio - 1)
    m = mass_matrix(M0, q1)
    f = -np.linalg.solve(m, coriolis(M0, q1, v) @ v + gravity(M0, q1))
    varpi = np.array(cfg.varpi) if ctype == "nftsmc_arbnn" else np.zeros(2)
    eq = np.array(r1.acceleration) - f - ed / o2 * (1 + o1) - varpi * s
    if ctype == "nftsmc":
        k = np.array(cfg.lumped_bound) + np.array(cfg.delta)
    elif ctype == "nftsmc_tde":
        k = np.array(cfg.delta) + np.array(cfg.tde_error_bound)
    else:
        k = np.array(cfg.delta) + np.array(cfg.tde_error_bound) + np.array(cfg.nn_error_bound)
    switch = np.sign(s) if switching == "sign" else np.clip(s / 0.05, -1, 1)
    ur = -k * switch

    np.testing.assert_allclose(out.velocity, v, rtol=1e-9)
    np.testing.assert_allclose(out.sliding_surface, s, rtol=1e-9)
    np.testing.assert_allclose(out.u_eq, m @ eq, rtol=1e-9)
    np.testing.assert_allclose(out.u_r, m @ ur, rtol=1e-9)
    # Step 1: the TDE has no acceleration yet (a needs two differences) and W_hat(dt=0) = 0.
    assert out.u_tde == (0.0, 0.0)
    assert out.u_nn == (0.0, 0.0)
    np.testing.assert_allclose(out.effort, m @ (eq + ur), rtol=1e-9)


def test_saturation_inside_the_layer_is_linear():
    cfg = NFTSMCConfig(switching="saturation", boundary_layer=10.0)
    controller = make_controller(cfg)
    q0, q1 = np.array([0.0, 0.0]), np.array([1e-6, -2e-6])
    r = ref([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    _prime(controller, q0, r)
    out = controller.step(DT_NS, (float(q1[0]), float(q1[1])), r)
    s = np.array(out.sliding_surface)
    assert np.all(np.abs(s) < 10.0) and np.all(s != 0)
    ur = -np.array(cfg.switching_gain()) * s / 10.0
    np.testing.assert_allclose(out.u_r, mass_matrix(M0, q1) @ ur, rtol=1e-9)


def _closed_loop(cfg, steps: int, plant_cfg: PlantConfig | None = None):
    """Drive the controller on the (full) plant; return the controller and per-step data."""
    plant = ArmPlant(plant_cfg or PlantConfig(initial_position=(0.0, 0.5), initial_velocity=(0.5, 0.0)))
    reference = make_reference(cfg.trajectory)
    controller = make_controller(cfg)
    data = []
    for k in range(steps):
        r = reference.sample(k * DT_NS * 1e-9)
        q = plant.state[:2]
        weights_before = np.array(controller.nn_weights())
        out = controller.step(k * DT_NS, q, r)
        data.append((np.array(q), r, out, weights_before))
        plant.step(out.effort)
    return controller, data


@pytest.mark.parametrize("cls", [NFTSMCTDEConfig, ProposedConfig])
@pytest.mark.parametrize("delay", [1, 3])
def test_tde_in_the_loop_is_eq_41(cls, delay):
    """Delta_hat_k = a_(k-L+1) - [M0^-1 U + F + N_hat]_(k-L), from the recorded loop."""
    cfg = cls(tde_delay=delay)
    _, data = _closed_loop(cfg, 60)
    qs = np.array([d[0] for d in data])
    vs = np.array([d[2].velocity for d in data])
    for k in range(delay + 2, len(data)):
        j = k - delay
        a = (vs[j + 1] - vs[j]) / DT  # central alignment: the second difference centred on t_j
        qj, vj, outj = qs[j], vs[j], data[j][2]
        m = mass_matrix(M0, qj)
        f = -np.linalg.solve(m, coriolis(M0, qj, vj) @ vj + gravity(M0, qj))
        g = np.linalg.solve(m, np.array(outj.effort)) + f + np.array(outj.nn_output)
        out = data[k][2]
        # a is a second difference of positions / dt^2: round-off ~ 1e-16 / 1e-8 ~ 1e-8 rad/s^2.
        np.testing.assert_allclose(out.tde_estimate, a - g, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(out.u_tde, -mass_matrix(M0, qs[k]) @ np.array(out.tde_estimate), rtol=1e-9)
    assert any(np.abs(d[2].tde_estimate).max() > 1e-3 for d in data)


@pytest.mark.parametrize("inputs", ["state", "error"])
def test_network_in_the_loop_is_eq_35_and_52(inputs):
    cfg = ProposedConfig(nn_inputs=inputs, nn_width=0.7, nn_learning_rate=3.0, nn_leakage=0.5)
    ratio = cfg.p / cfg.l
    centres = np.outer(cfg.nn_centres, np.ones(4))
    controller, data = _closed_loop(cfg, 200)
    w = np.zeros((len(cfg.nn_centres), 2))
    for q, r, out, w_before in data:
        np.testing.assert_allclose(w_before.reshape(-1, 2), w, rtol=1e-9, atol=1e-15)
        v = np.array(out.velocity)
        x = np.concatenate([q, v]) if inputs == "state" else np.concatenate(
            [q - np.array(r.position), v - np.array(r.velocity)])
        mu = np.exp(-np.sum((x - centres) ** 2, axis=1) / (2 * cfg.nn_width**2))
        np.testing.assert_allclose(out.nn_output, w.T @ mu, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(out.u_nn, -mass_matrix(M0, q) @ (w.T @ mu), rtol=1e-9, atol=1e-15)
        ed = v - np.array(r.velocity)
        o2s = ratio * np.array(cfg.c2) * np.abs(ed) ** (ratio - 1) * np.array(out.sliding_surface)
        w = w + out.dt * (cfg.nn_learning_rate * np.outer(mu, o2s) - cfg.nn_leakage * w)
    np.testing.assert_allclose(controller.nn_weights(), w.ravel(), rtol=1e-9, atol=1e-15)
    assert np.abs(w).max() > 1e-6  # the network did learn something


def test_enable_nn_false_has_no_network():
    controller = make_controller(ProposedConfig(enable_nn=False))
    assert controller.network is None
    _, data = _closed_loop(ProposedConfig(enable_nn=False), 30)
    assert all(d[2].nn_output == (0.0, 0.0) for d in data)
    assert controller.nn_weights() == []


@pytest.mark.parametrize("ctype", list(CONFIG_CLASSES))
def test_effort_parts_add_up(ctype):
    _, data = _closed_loop(CONFIG_CLASSES[ctype](), 500)
    for _, _, out, _ in data:
        total = np.array(out.u_eq) + np.array(out.u_nn) + np.array(out.u_tde) + np.array(out.u_r)
        np.testing.assert_allclose(total, out.effort, rtol=0, atol=1e-9)
    if ctype == "nftsmc_arbnn":
        assert any(d[2].u_nn != (0.0, 0.0) for d in data) and any(d[2].u_tde != (0.0, 0.0) for d in data)


def test_reset_replays_the_same_commands():
    cfg = ProposedConfig()
    controller, data = _closed_loop(cfg, 50)
    controller.reset()
    assert controller.nn_weights() == [0.0] * (2 * len(cfg.nn_centres))
    for k, (q, r, out, _) in enumerate(data):
        assert controller.step(k * DT_NS, (float(q[0]), float(q[1])), r) == out


def test_make_controller_rejects_unknown_config():
    from arm_controller.controllers.config import ControllerConfig

    with pytest.raises(TypeError, match="is not a config of 'nftsmc_arbnn'"):
        registry.make_controller(ControllerConfig())


def test_registry_lists_the_paper_laws_in_order_with_labels():
    names = registry.controller_types()
    assert names[:4] == ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")
    assert [registry.label(n) for n in names[:4]] == ["PID", "NFTSMC", "NFTSMC+TDE", "Proposed"]
    assert registry.label("not_installed") == "not_installed"
    assert [registry.rank(n) for n in names[:4]] == [0, 1, 2, 3]
    assert registry.rank("not_installed") == registry.UNRANKED > max(registry.rank(n) for n in names)
    for name in names[:4]:
        plugin = registry.get(name)
        assert plugin.term_names == ("sliding_surface", "u_eq", "u_nn", "u_tde", "u_r", "tde_estimate", "nn_output")
        assert plugin.config_class().controller_type == name
    with pytest.raises(ConfigError, match="expected one of pid, nftsmc, nftsmc_tde, nftsmc_arbnn"):
        registry.get("fuzzy")


def test_hooks_sample_gap_keeps_what_was_learnt():
    """sample_gap forgets the differentiator and TDE history; PID keeps its integral, ARBNN its weights."""
    pid = registry.make_controller(PIDConfig())
    for k in range(5):
        pid.step(k * DT_NS, (0.01 * k, -0.02 * k), ref([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]))
    smc, _ = _closed_loop(ProposedConfig(), 50)
    integral, weights = pid.integral, smc.weights()
    assert integral != (0.0, 0.0) and any(weights)
    pid.sample_gap()
    smc.sample_gap()
    assert pid.integral == integral and smc.weights() == weights
    assert pid.step(10 * DT_NS, (0.0, 0.0), ref([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])).dt == 0.0
    assert smc.use_delay_time(1e-3, 0.05) and not pid.use_delay_time(1e-3, 0.05)
    assert pid.weights() == [] and pid.weight_norm() == 0.0
    assert smc.weight_norm() == pytest.approx(math.hypot(*weights))


def _continue(law, config, steps: int = 30):
    """The next ``steps`` outputs of ``law`` on a fixed probe, from k = 50 on (after _closed_loop's 50)."""
    return [law.step(*args) for args in _probe_args(config, steps)]


@pytest.mark.parametrize("ctype", ["pid", *SMC_TYPES])
def test_reconfigure_takes_new_gains_and_keeps_the_state(ctype):
    """A gain change in place equals a law built with the new gains that inherits the old state."""
    import copy

    cls = CONFIG_CLASSES[ctype]
    old = cls()
    field_name = "kp" if ctype == "pid" else "alpha"
    new = dataclasses.replace(old, **{field_name: (150.0, 80.0) if ctype == "pid" else 1.6})
    law, _ = _closed_loop(old, 50)
    twin = copy.deepcopy(law.law)  # the same state, to be given the new gains by construction
    built = registry.make_controller(new)
    for name in ("differentiator", "tde", "network", "integral"):
        if hasattr(twin, name):
            setattr(built, name, getattr(twin, name))
    stale = copy.deepcopy(law.law)  # the same state, keeping the old gains
    before = law.weights()
    assert law.reconfigure(new, frozenset({field_name}))
    assert law.config == new and law.weights() == before  # what was learnt stays
    ours = [out.out for out in _continue(law, new)]
    assert ours == [built.step(*args) for args in _probe_args(new)]
    assert ours != [stale.step(*args) for args in _probe_args(new)]  # the new gains do change the output


def _probe_args(config, steps: int = 30):
    reference = make_reference(config.trajectory)
    return [((50 + k) * DT_NS, (0.01 * k, 0.5 - 0.02 * k), reference.sample((50 + k) * DT * 1.0)) for k in range(steps)]


@pytest.mark.parametrize(("ctype", "changes"), [
    ("nftsmc_tde", {"tde_delay": 3}), ("nftsmc_arbnn", {"enable_nn": False}), ("nftsmc_arbnn", {"nn_width": 2.0}),
    ("pid", {"joint_names": ("a", "b")}),
])
def test_reconfigure_refuses_a_change_of_structure(ctype, changes):
    law = registry.make_controller(CONFIG_CLASSES[ctype]())
    assert not law.reconfigure(dataclasses.replace(law.config, **changes), frozenset(changes))


def test_reconfigure_default_is_rebuild():
    from arm_controller.controllers.base import ControllerBase

    assert ControllerBase().reconfigure(PIDConfig(), frozenset({"kp"})) is False


def test_switching_gains_follow_the_equations():
    assert NFTSMCConfig(lumped_bound=(1.0, 2.0), delta=(0.5, 0.25)).switching_gain() == (1.5, 2.25)
    assert NFTSMCTDEConfig(tde_error_bound=(1.0, 2.0), delta=(0.5, 0.25)).switching_gain() == (1.5, 2.25)
    assert ProposedConfig(tde_error_bound=(1.0, 2.0), delta=(0.5, 0.25),
                          nn_error_bound=(0.125, 0.5)).switching_gain() == (1.625, 2.75)


# --- measurement -------------------------------------------------------------------------


def test_backward_difference_of_a_quadratic():
    diff = BackwardDifference()
    # q(t) = c t^2: backward differences v_k = c (2k - 1) dt, a_k = 2c exactly (up to round-off).
    c = (3.0, -1.5)
    outs = [diff.update(k * DT_NS, (c[0] * (k * DT) ** 2, c[1] * (k * DT) ** 2), (9.0, 9.0)) for k in range(6)]
    assert outs[0] == (0.0, (9.0, 9.0), None)  # the initial guess, no acceleration
    assert outs[1][2] is None
    for k in range(1, 6):
        np.testing.assert_allclose(outs[k][1], np.array(c) * (2 * k - 1) * DT, rtol=1e-9)
    for k in range(2, 6):
        np.testing.assert_allclose(outs[k][2], 2 * np.array(c), rtol=1e-6)
    with pytest.raises(ValueError, match="not after"):
        diff.update(5 * DT_NS, (0.0, 0.0), (0.0, 0.0))


# --- tracking on the nominal plant -------------------------------------------------------


@pytest.fixture(scope="module")
def nominal_runs():
    return {(c, t): run_inprocess(NOMINAL, CONFIG_CLASSES[c](trajectory=t))
            for t in ("periodic", "aperiodic") for c in CONFIG_CLASSES}


def _required_torque_bound(trajectory: str) -> np.ndarray:
    """max_t |M0 qd'' + C0 qd' + G0| per joint along the reference (what PID must supply)."""
    reference = make_reference(trajectory)
    worst = np.zeros(2)
    for t in np.linspace(0.0, NOMINAL.duration, 2001):
        qd, vd, ad = (np.array(x) for x in reference.sample(float(t)))
        tau = mass_matrix(M0, qd) @ ad + coriolis(M0, qd, vd) @ vd + gravity(M0, qd)
        worst = np.maximum(worst, np.abs(tau))
    return worst


@pytest.mark.parametrize("trajectory", ["periodic", "aperiodic"])
@pytest.mark.parametrize("ctype", SMC_TYPES)
def test_smc_family_tracks_the_nominal_plant(nominal_runs, ctype, trajectory):
    """Bound 1e-3 rad: with no model error, friction, noise, payload or backlash, what is left
    is the initial velocity guess (zero, so e'(0) = -qd'(0)) and chattering of k sign(s) at
    10 kHz (a velocity ripple ~ k dt ~ 3e-3 rad/s). Each law must do better on the nominal plant
    than the paper's worst SMC joint does on the perturbed one (6.5e-3 rad, Table 2)."""
    result = nominal_runs[ctype, trajectory]
    scores = score_run(result)
    assert result.steps == 20_000
    assert max(scores.position) < 1e-3, scores
    error = result["position"] - result["reference_position"]
    assert np.abs(error[result.time > 0.5]).max() < 1e-3  # and stays small, not only on average
    worst_paper = max(max(paper_rmse(trajectory, c)["position"]) for c in SMC_TYPES)
    assert max(scores.position) < worst_paper


@pytest.mark.parametrize("trajectory", ["periodic", "aperiodic"])
def test_pid_tracks_the_nominal_plant(nominal_runs, trajectory):
    """PID has no gravity compensation, so quasi-statically P e balances the torque the arm
    needs: |e_j| <~ max|tau*_j| / P_j (tau* = M0 qd'' + C0 qd' + G0 along the reference,
    ~7.6 N m / 100 on joint 1); the I term only reduces that. Also < 5e-2 rad."""
    scores = score_run(nominal_runs["pid", trajectory])
    bound = _required_torque_bound(trajectory) / np.array(PIDConfig().kp)
    assert np.all(np.array(scores.position) < bound), (scores, bound)
    assert max(scores.position) < 5e-2
    assert min(scores.position) > 1e-4  # a PID without model terms does lag: not vacuous


def test_nominal_smc_beats_pid(nominal_runs):
    for trajectory in ("periodic", "aperiodic"):
        pid = max(score_run(nominal_runs["pid", trajectory]).position)
        for ctype in SMC_TYPES:
            assert max(score_run(nominal_runs[ctype, trajectory]).position) < pid / 30


def test_engine_starts_on_the_reference(nominal_runs):
    for (_, trajectory), result in nominal_runs.items():
        r0 = make_reference(trajectory).sample(0.0)
        np.testing.assert_array_equal(result["position"][0], r0.position)
        np.testing.assert_array_equal(result["true_velocity"][0], r0.velocity)


def test_engine_parts_add_up_in_recorded_runs(nominal_runs):
    for result in nominal_runs.values():
        total = result["u_eq"] + result["u_nn"] + result["u_tde"] + result["u_r"]
        np.testing.assert_allclose(total, result["effort"], rtol=0, atol=1e-9)


def test_nominal_plant_really_is_nominal():
    plant = ArmPlant(NOMINAL)
    assert plant.model.factor == 1.0
    assert plant.backlash.half_width == 0.0
    assert plant.disturbance.bound == (0.0, 0.0)
    assert dataclasses.replace(NOMINAL, duration=1.0).steps == 10_000
    assert not math.isnan(plant.energy())
