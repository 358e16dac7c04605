"""arm_sim.chain: a serial chain's dynamics from a URDF, against physics and two independent computations.

* the paper's arm, ``urdf/two_link.urdf``, against the closed form of arm_sim.dynamics (1e-12);
* the shipped arms and random 6-joint chains (random axes, placements, masses, inertias)
  against Pinocchio's CRBA, nonlinear effects, ABA and generalized gravity (1e-10);
* physics: G = dP/dq (central differences), M symmetric positive definite, and energy
  conserved by the unforced arm (RK4);
* bad URDFs are one-line errors naming the joint or link.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arm_sim import chain
from arm_sim.dynamics import ArmParameters, coriolis, gravity, mass_matrix

pin = pytest.importorskip("pinocchio", reason="pin (Pinocchio, a test dependency) is not installed")

REPO = Path(__file__).resolve().parents[3]
TWO_LINK = REPO / "urdf" / "two_link.urdf"
SHIPPED = sorted((REPO / "urdf").glob("*.urdf"))
STATES = 1000


def _pin_model(text: str) -> tuple[object, object]:
    model = pin.buildModelFromXML(text)
    return model, model.createData()


def _random_chain_urdf(rng: np.random.Generator, joints: int = 6) -> str:
    """A URDF of ``joints`` revolute joints with random axes, placements, masses and full inertias."""

    def vec(values: np.ndarray) -> str:
        return " ".join(repr(float(v)) for v in values)

    parts = ['<robot name="random">', '<link name="base"/>']
    for i in range(joints):
        a = rng.normal(size=(3, 3))
        inertia = a @ a.T + 0.05 * np.eye(3)  # symmetric positive definite
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        xyz, rpy, com = rng.uniform(-0.4, 0.4, 3), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.2, 0.2, 3)
        parent = "base" if i == 0 else f"l{i - 1}"
        names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        tensor = " ".join(f'{k}="{float(v)!r}"' for k, v in zip(names, inertia[np.triu_indices(3)], strict=True))
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{vec(xyz)}" rpy="{vec(rpy)}"/><axis xyz="{vec(axis)}"/>'
            '<limit lower="-3" upper="3" effort="10" velocity="1"/></joint>'
            f'<link name="l{i}"><inertial><origin xyz="{vec(com)}" rpy="0 0 0"/>'
            f'<mass value="{float(rng.uniform(0.2, 5.0))!r}"/>'
            f"<inertia {tensor}/>"
            '</inertial></link>')
    parts.append("</robot>")
    return "".join(parts)


def _compare_with_pinocchio(text: str, states: int, rng: np.random.Generator) -> float:
    """Largest difference from Pinocchio over ``states`` random states (M, C q' + G, q'', G), absolute
    for quantities up to 1 and relative to the largest entry above."""
    model, data = _pin_model(text)
    arm = chain.chain_from_model(model, "test")
    worst = 0.0
    for _ in range(states):
        n = arm.n_joints
        q, qd, tau = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-20.0, 20.0, n)
        m_pin = pin.crba(model, data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T  # CRBA fills the upper triangle
        pairs = [
            (chain.mass_matrix(*arm.arrays[:6], q), m_pin),
            (chain.nonlinear_effects(*arm.arrays, q, qd), pin.nonLinearEffects(model, data, q, qd)),
            (chain.forward_dynamics(*arm.arrays, q, qd, tau), pin.aba(model, data, q, qd, tau)),
            (chain.gravity_torque(*arm.arrays, q), pin.computeGeneralizedGravity(model, data, q)),
        ]
        # Relative to the quantity's size, once it exceeds 1: a light wrist's q'' reaches 1e5 rad/s^2.
        worst = max(worst, *(float(np.max(np.abs(ours - theirs)) / max(1.0, float(np.max(np.abs(theirs)))))
                             for ours, theirs in pairs))
    return worst


def test_the_papers_arm_from_its_urdf_is_the_closed_form() -> None:
    arm = chain.load_urdf(TWO_LINK)
    assert arm.joint_names == ("joint1", "joint2") and arm.n_joints == 2
    model = ArmParameters().scaled(1.0)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(STATES):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5.0, 5.0, 2)
        closed_m = mass_matrix(model, q)
        closed_n = coriolis(model, q, qd) @ qd + gravity(model, q)
        worst = max(worst, float(np.max(np.abs(chain.mass_matrix(*arm.arrays[:6], q) - closed_m))),
                    float(np.max(np.abs(chain.nonlinear_effects(*arm.arrays, q, qd) - closed_n))))
    assert worst < 1e-12, worst


@pytest.mark.parametrize("urdf", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_arm_agrees_with_pinocchio(urdf: Path) -> None:
    assert _compare_with_pinocchio(urdf.read_text(), STATES, np.random.default_rng(2)) < 1e-10


def test_random_six_joint_chains_agree_with_pinocchio() -> None:
    rng = np.random.default_rng(3)
    worst = max(_compare_with_pinocchio(_random_chain_urdf(rng), STATES // 10, rng) for _ in range(10))
    assert worst < 1e-10, worst


def test_gravity_is_the_gradient_of_the_potential_energy() -> None:
    rng = np.random.default_rng(4)
    arm = chain.chain_from_model(_pin_model(_random_chain_urdf(rng))[0], "test")
    rot, trans, axis, mass, com, _, grav = arm.arrays
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, arm.n_joints)
        numeric = np.array([(chain.potential_energy(rot, trans, axis, mass, com, grav, q + h * e)
                             - chain.potential_energy(rot, trans, axis, mass, com, grav, q - h * e)) / (2 * h)
                            for e in np.eye(arm.n_joints)])
        assert np.allclose(chain.gravity_torque(*arm.arrays, q), numeric, rtol=1e-7, atol=1e-7)


def test_mass_matrix_is_symmetric_positive_definite() -> None:
    rng = np.random.default_rng(5)
    arm = chain.chain_from_model(_pin_model(_random_chain_urdf(rng))[0], "test")
    for _ in range(50):
        m = chain.mass_matrix(*arm.arrays[:6], rng.uniform(-np.pi, np.pi, arm.n_joints))
        assert np.array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0.0


def test_the_unforced_arm_keeps_its_energy() -> None:
    """RK4 of q'' = FD(q, q', 0) over 1 s at 1e-4 s: kinetic + potential energy constant to 1e-9 relative."""
    rng = np.random.default_rng(6)
    arm = chain.chain_from_model(_pin_model(_random_chain_urdf(rng, joints=3))[0], "test")
    rot, trans, axis, mass, com, inertia, grav = arm.arrays
    zero = np.zeros(arm.n_joints)

    def energy(q: np.ndarray, qd: np.ndarray) -> float:
        kinetic = 0.5 * qd @ chain.mass_matrix(rot, trans, axis, mass, com, inertia, q) @ qd
        return float(kinetic + chain.potential_energy(rot, trans, axis, mass, com, grav, q))

    def deriv(x: np.ndarray) -> np.ndarray:
        q, qd = x[:arm.n_joints], x[arm.n_joints:]
        return np.concatenate([qd, chain.forward_dynamics(*arm.arrays, q, qd, zero)])

    x = np.concatenate([rng.uniform(-1, 1, arm.n_joints), rng.uniform(-1, 1, arm.n_joints)])
    start = energy(x[:arm.n_joints], x[arm.n_joints:])
    dt = 1e-4
    for _ in range(10_000):
        k1 = deriv(x)
        k2 = deriv(x + 0.5 * dt * k1)
        k3 = deriv(x + 0.5 * dt * k2)
        k4 = deriv(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    end = energy(x[:arm.n_joints], x[arm.n_joints:])
    assert abs(end - start) <= 1e-9 * max(1.0, abs(start)), (start, end)


def test_joint_frames_match_pinocchio_forward_kinematics() -> None:
    rng = np.random.default_rng(7)
    model, data = _pin_model(_random_chain_urdf(rng))
    arm = chain.chain_from_model(model, "test")
    q = rng.uniform(-np.pi, np.pi, arm.n_joints)
    orientation, origin = chain.joint_frames(arm.rotation, arm.translation, arm.axis, q)
    pin.forwardKinematics(model, data, q)
    for i in range(arm.n_joints):
        assert np.allclose(orientation[i], data.oMi[i + 1].rotation, atol=1e-12)
        assert np.allclose(origin[i], data.oMi[i + 1].translation, atol=1e-12)


_GOOD = TWO_LINK.read_text()


@pytest.mark.parametrize(("change", "message"), [
    (lambda t: t.replace('<joint name="joint2" type="revolute">', '<joint name="joint2" type="prismatic">'),
     "joint 'joint2' is prismatic; only revolute joints can be simulated"),
    (lambda t: t.replace('<mass value="0.85"/>', '<mass value="nan"/>'),
     "Could not parse inertial element for Link [link2]"),
    (lambda t: t.replace('<origin xyz="0.35 0 0" rpy="0 0 0"/>', '<origin xyz="nan 0 0" rpy="0 0 0"/>'),
     "Unable to parse component [nan] to a double (while parsing a vector value); "
     "Malformed parent origin element for joint [joint2]"),
    (lambda t: t.replace('<inertial>\n      <origin xyz="0.155 0 0" rpy="0 0 0"/>\n      <mass value="0.85"/>\n'
                         '      <inertia ixx="0.02042" ixy="0" ixz="0" iyy="0.02042" iyz="0" izz="0.02042"/>\n'
                         '    </inertial>', ''),
     "the body moved by joint 'joint2' has no mass (a link without <inertial>?)"),
    (lambda t: t.replace('<mass value="0.85"/>', '<mass value="0.0"/>'),
     "the body moved by joint 'joint2' has no mass (a link without <inertial>?)"),
    (lambda t: t.replace('<parent link="link1"/>\n    <child link="link2"/>',
                         '<parent link="base_link"/>\n    <child link="link2"/>'),
     "joint 'joint2' branches off"),
    (lambda t: t.replace("<robot", "<rob"), "is not a URDF Pinocchio can read"),
])
def test_a_bad_urdf_is_one_line_naming_what_is_wrong(tmp_path: Path, change: object, message: str) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(change(_GOOD))  # type: ignore[operator]
    with pytest.raises(chain.UrdfError) as caught:
        chain.load_urdf(path)
    text = str(caught.value)
    assert message in text and "\n" not in text and str(path) in text, text


def test_a_missing_urdf_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(chain.UrdfError, match="cannot be read"):
        chain.load_urdf(tmp_path / "none.urdf")


def test_the_ur5e_is_the_manufacturers_dh_chain() -> None:
    """urdf/ur5e.urdf's joint frames are the product of UR's standard DH transforms, at any q."""
    arm = chain.load_urdf(REPO / "urdf" / "ur5e.urdf")
    assert arm.joint_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                               "wrist_2_joint", "wrist_3_joint")
    assert np.isclose(arm.mass.sum(), 3.761 + 8.058 + 2.846 + 1.37 + 1.3 + 0.365)
    d = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
    a = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
    alpha = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)

    def dh(theta: float, i: int) -> np.ndarray:
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha[i]), np.sin(alpha[i])
        return np.array([[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st],
                         [0.0, sa, ca, d[i]], [0.0, 0.0, 0.0, 1.0]])

    rng = np.random.default_rng(8)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        orientation, origin = chain.joint_frames(arm.rotation, arm.translation, arm.axis, q)
        pose = np.eye(4)
        for i in range(6):  # URDF joint i's frame is DH frame i-1 turned by q_i: same origin, same z axis
            assert np.allclose(origin[i], pose[:3, 3], atol=1e-12)
            assert np.allclose(orientation[i][:, 2], pose[:3, 2], atol=1e-12)
            pose = pose @ dh(q[i], i)
