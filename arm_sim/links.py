"""The links of a URDF arm as frames: the transforms ``/tf`` carries, from the chain's forward kinematics.

A URDF joint (revolute or fixed) places its child link in its parent link. ROS's
robot_state_publisher publishes one transform per URDF joint, parent link -> child link;
:func:`joint_transforms` computes the same ones from :func:`arm_sim.chain.joint_frames`
(the compiled forward kinematics of the moving joints), so ``/tf`` and the dynamics come
from one reading of the URDF. :class:`LinkFrames` is that reading: for every link, the
moving joint its frame is fixed to and its constant placement in that joint's frame
(Pinocchio's BODY frames), and the URDF's joints between links (its JOINT and
FIXED_JOINT frames). ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from arm_sim.chain import Chain, UrdfError, joint_frames

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Edge:
    """One URDF joint between two links (indices into :attr:`LinkFrames.links`)."""

    name: str
    parent: int
    child: int


@dataclass(frozen=True)
class LinkFrames:
    """Where each link of a URDF is, relative to the moving joints of its :class:`~arm_sim.chain.Chain`."""

    links: tuple[str, ...]  # every link, the root first
    joint: IntArray  # (L,): the moving joint (chain index) each link's frame is fixed to; -1: the base
    rotation: FloatArray  # (L, 3, 3): the link's frame in that joint's frame (the base's for -1)
    translation: FloatArray  # (L, 3)
    edges: tuple[Edge, ...]  # the URDF's joints, in the URDF's order

    @property
    def root(self) -> str:
        """The root link (the fixed frame of the arm)."""
        return self.links[0]


def frames_from_model(model: object, where: str) -> LinkFrames:
    """The :class:`LinkFrames` of a Pinocchio ``Model`` read from a URDF (``where`` names it in errors).

    Pinocchio keeps one BODY frame per URDF link (placed in the frame of the moving joint
    it hangs from) and one JOINT or FIXED_JOINT frame per URDF joint, whose parent frame
    is the parent link's BODY frame and which is the parent frame of the child link's."""
    import pinocchio as pin  # a heavy import: only where an arm is read

    frames = list(model.frames)  # type: ignore[attr-defined]
    body = pin.FrameType.BODY
    kinds = (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)
    bodies = [i for i, f in enumerate(frames) if f.type == body]
    if not bodies:
        raise UrdfError(where, "has no link")
    index = {frame: k for k, frame in enumerate(bodies)}
    rotation = np.array([np.array(frames[i].placement.rotation, dtype=float) for i in bodies])
    translation = np.array([np.array(frames[i].placement.translation, dtype=float) for i in bodies])
    joint = np.array([int(frames[i].parentJoint) - 1 for i in bodies], dtype=np.int64)
    child_of = {int(frames[i].parentFrame): i for i in bodies}
    edges = []
    for j, frame in enumerate(frames):
        if frame.type in kinds and j in child_of and int(frame.parentFrame) in index:
            edges.append(Edge(str(frame.name), index[int(frame.parentFrame)], index[child_of[j]]))
    return LinkFrames(links=tuple(str(frames[i].name) for i in bodies), joint=joint, rotation=rotation,
                      translation=translation, edges=tuple(edges))


def link_poses(links: LinkFrames, chain: Chain, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each link's orientation (L, 3, 3) and origin (L, 3) in the base frame at joint position ``q``."""
    orientation, origin = joint_frames(chain.rotation, chain.translation, chain.axis, np.asarray(q, dtype=float))
    rot = np.empty_like(links.rotation)
    pos = np.empty_like(links.translation)
    for k, j in enumerate(links.joint):
        if j < 0:
            rot[k], pos[k] = links.rotation[k], links.translation[k]
        else:
            rot[k] = orientation[j] @ links.rotation[k]
            pos[k] = origin[j] + orientation[j] @ links.translation[k]
    return rot, pos


def joint_transforms(links: LinkFrames, chain: Chain, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per URDF joint (:attr:`LinkFrames.edges`), the child link's frame in the parent link's:
    rotation (E, 3, 3) and translation (E, 3), what robot_state_publisher sends on /tf."""
    rot, pos = link_poses(links, chain, q)
    out_r = np.empty((len(links.edges), 3, 3))
    out_p = np.empty((len(links.edges), 3))
    for e, edge in enumerate(links.edges):
        parent_t = rot[edge.parent].T
        out_r[e] = parent_t @ rot[edge.child]
        out_p[e] = parent_t @ (pos[edge.child] - pos[edge.parent])
    return out_r, out_p


def quaternion(r: FloatArray) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of rotation matrix ``r`` (Shepperd's method), ``w >= 0``."""
    m = np.asarray(r, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        x, y, z, w = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        x, y, z, w = 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        x, y, z, w = (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        x, y, z, w = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    return x / norm, y / norm, z / norm, w / norm


def rotation_matrix(x: float, y: float, z: float, w: float) -> FloatArray:
    """The rotation matrix of the quaternion ``(x, y, z, w)`` (normalised first): :func:`quaternion`'s inverse."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
