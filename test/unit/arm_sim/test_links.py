"""arm_sim.links: the transforms /tf carries (one per URDF joint, parent link -> child link), against Pinocchio.

For the shipped arms and a random chain with fixed links hung off it, at random joint
positions, every URDF joint's transform equals the one Pinocchio's forward kinematics
gives between the two links' frames (``oMf``), and the quaternions are those rotations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arm_sim import chain, links

pin = pytest.importorskip("pinocchio", reason="pin (Pinocchio, a test dependency) is not installed")

REPO = Path(__file__).resolve().parents[3]
SHIPPED = sorted((REPO / "urdf").glob("*.urdf"))

# Three revolute joints with a fixed tool on the tip and a fixed sensor branching off link 1.
_BRANCHED = """<robot name="branched">
  <link name="world"/>
  <joint name="to_base" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.2 0.1 -0.4"/></joint>
  <link name="base"/>
  <joint name="a" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.2" rpy="0.3 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial></link>
  <joint name="sensor_joint" type="fixed"><parent link="l1"/><child link="sensor"/>
    <origin xyz="0.05 0.02 0" rpy="0 1.2 0"/></joint>
  <link name="sensor"/>
  <joint name="b" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0" rpy="0 0.5 0.1"/>
    <axis xyz="0 1 0"/></joint>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial></link>
  <joint name="c" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.25 0.1 0" rpy="0 0 0"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l3"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial></link>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.1 0 0"/></joint>
  <link name="tool"/>
</robot>"""


def _pin_q(model: object, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of joint angles ``q``: a continuous joint is (cos q, sin q) there."""
    out: list[float] = []
    for joint, angle in zip(list(model.joints)[1:], q, strict=True):  # type: ignore[attr-defined]
        out += [np.cos(angle), np.sin(angle)] if joint.nq == 2 else [angle]
    return np.array(out)


def _models(text: str) -> tuple[object, object, chain.Chain, links.LinkFrames]:
    model = chain.model_from_urdf(text, "test")
    return model, model.createData(), chain.chain_from_model(model, "test"), links.frames_from_model(model, "test")


@pytest.mark.parametrize("text", [p.read_text() for p in SHIPPED] + [_BRANCHED],
                         ids=[p.name for p in SHIPPED] + ["branched"])
def test_every_urdf_joints_transform_is_pinocchios(text: str) -> None:
    model, data, arm, frames = _models(text)
    urdf_joints = {f.name for f in model.frames if f.type in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)}
    assert {e.name for e in frames.edges} == urdf_joints - {"universe"}
    body = {frames.links[k]: model.getFrameId(frames.links[k]) for k in range(len(frames.links))}
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, arm.n_joints)
        pin.framesForwardKinematics(model, data, _pin_q(model, q))
        rot, trans = links.joint_transforms(frames, arm, q)
        for e, edge in enumerate(frames.edges):
            expected = data.oMf[body[frames.links[edge.parent]]].actInv(data.oMf[body[frames.links[edge.child]]])
            assert np.allclose(rot[e], expected.rotation, atol=1e-12), edge
            assert np.allclose(trans[e], expected.translation, atol=1e-12), edge
            x, y, z, w = links.quaternion(rot[e])
            assert abs(x * x + y * y + z * z + w * w - 1.0) < 1e-12 and w >= 0.0
            assert np.allclose(links.rotation_matrix(x, y, z, w), rot[e], atol=1e-12)
            theirs = pin.Quaternion(expected.rotation).coeffs()  # (x, y, z, w), either sign
            assert np.allclose(np.abs(np.dot(theirs, (x, y, z, w))), 1.0, atol=1e-12)


def test_the_branched_chain_keeps_the_urdfs_tree() -> None:
    _, _, _, frames = _models(_BRANCHED)
    assert frames.root == "world"
    tree = {(e.name, frames.links[e.parent], frames.links[e.child]) for e in frames.edges}
    assert tree == {("to_base", "world", "base"), ("a", "base", "l1"), ("sensor_joint", "l1", "sensor"),
                    ("b", "l1", "l2"), ("c", "l2", "l3"), ("tool_joint", "l3", "tool")}


def test_quaternions_of_every_kind_of_rotation() -> None:
    """Shepperd's four branches: near-identity, and half turns about x, y and z."""
    rng = np.random.default_rng(12)
    cases = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for _ in range(200):
        a = rng.normal(size=(3, 3))
        u, _, vt = np.linalg.svd(a)
        cases.append(u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt)
    for r in cases:
        assert np.allclose(links.rotation_matrix(*links.quaternion(r)), r, atol=1e-12)
