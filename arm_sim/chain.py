"""Rigid-body dynamics of a serial chain of revolute joints, from a URDF.

An arm is data (:class:`Chain`): for each moving joint i, the fixed placement of its frame
in the frame of the link before it (``rotation[i]``, ``translation[i]``), its unit axis,
and the mass, centre of mass and inertia (about the centre of mass) of the body it moves,
all in the joint's frame. The functions below take those arrays and a state and are
written once, in the subset of Python that numba compiles (:mod:`arm_sim.jit`), so the
plant, the laws' nominal model and the batch engine call the same code:

* :func:`inverse_dynamics`, the recursive Newton-Euler algorithm (Luh, Walker & Paul
  1980; Craig, *Introduction to Robotics*, Sec. 6.5): tau = M(q) q'' + C(q, q') q' + G(q);
* :func:`nonlinear_effects` (C q' + G) and :func:`gravity_torque` (G), the same with
  q'' = 0 and q' = 0;
* :func:`mass_matrix`, column j being the inverse dynamics of q'' = e_j without gravity
  or velocity;
* :func:`forward_dynamics`, q'' = M^-1 (tau - C q' - G), by a Cholesky factorisation.

Gravity enters as an upward acceleration of the base (the standard trick), so G needs
no pass of its own. For the paper's arm (``urdf/two_link.urdf``) these equal the closed
form of :mod:`arm_sim.dynamics`; for any arm they equal Pinocchio's algorithms
(``test/unit/arm_sim/test_chain.py``). The URDF is read by Pinocchio (``pin``), whose
parser also folds the links fixed to a moving body into that body's inertia.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit
from arm_sim.params import ConfigError

FloatArray = npt.NDArray[np.float64]

URDF_KEY = "urdf"  # the parameter an error names


class UrdfError(ConfigError):
    """A URDF that is not a serial chain of revolute joints with finite, positive inertias."""

    def __init__(self, path: str | Path, message: str) -> None:
        super().__init__(URDF_KEY, f"{path}: {message}")


@dataclass(frozen=True)
class Chain:
    """A serial chain of n revolute joints: the arrays the dynamics functions take."""

    name: str
    joint_names: tuple[str, ...]
    rotation: FloatArray  # (n, 3, 3): joint i's frame in the frame of joint i - 1 at q = 0
    translation: FloatArray  # (n, 3): joint i's origin in the frame of joint i - 1
    axis: FloatArray  # (n, 3): unit axis of joint i in its own frame
    mass: FloatArray  # (n,)
    com: FloatArray  # (n, 3): centre of mass of body i in joint i's frame
    inertia: FloatArray  # (n, 3, 3): inertia of body i about its centre of mass, joint i's frame
    gravity: FloatArray  # (3,): the gravity vector in the base frame [m/s^2]

    @property
    def n_joints(self) -> int:
        """The number of moving joints."""
        return len(self.joint_names)

    @property
    def arrays(self) -> tuple[FloatArray, ...]:
        """``(rotation, translation, axis, mass, com, inertia, gravity)``, the functions' first arguments."""
        return (self.rotation, self.translation, self.axis, self.mass, self.com, self.inertia, self.gravity)


# ---- the dynamics, compiled --------------------------------------------------------


@jit
def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@jit
def _mv(m: FloatArray, v: FloatArray) -> FloatArray:
    """m v for a 3x3 m (loops: numba's ``@`` needs a BLAS)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = m[i, 0] * v[0] + m[i, 1] * v[1] + m[i, 2] * v[2]
    return out


@jit
def _mtv(m: FloatArray, v: FloatArray) -> FloatArray:
    """m^T v for a 3x3 m."""
    out = np.empty(3)
    for i in range(3):
        out[i] = m[0, i] * v[0] + m[1, i] * v[1] + m[2, i] * v[2]
    return out


@jit
def _joint_rotation(fixed: FloatArray, axis: FloatArray, angle: float) -> FloatArray:
    """``fixed @ Rot(axis, angle)`` (Rodrigues), the frame of a joint turned by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = axis[0], axis[1], axis[2]
    t = 1.0 - c
    r = np.empty((3, 3))
    r[0, 0] = c + x * x * t
    r[0, 1] = x * y * t - z * s
    r[0, 2] = x * z * t + y * s
    r[1, 0] = y * x * t + z * s
    r[1, 1] = c + y * y * t
    r[1, 2] = y * z * t - x * s
    r[2, 0] = z * x * t - y * s
    r[2, 1] = z * y * t + x * s
    r[2, 2] = c + z * z * t
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = fixed[i, 0] * r[0, j] + fixed[i, 1] * r[1, j] + fixed[i, 2] * r[2, j]
    return out


@jit
def inverse_dynamics(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                     com: FloatArray, inertia: FloatArray, gravity: FloatArray,
                     q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
    """tau = M(q) q'' + C(q, q') q' + G(q), recursive Newton-Euler over the chain."""
    n = q.shape[0]
    rot = np.empty((n, 3, 3))  # R_i: frame i in frame i - 1
    w = np.zeros((n, 3))  # angular velocity of body i, in frame i
    wd = np.zeros((n, 3))  # its angular acceleration
    a = np.zeros((n, 3))  # linear acceleration of frame i's origin (gravity included)
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    w_prev = np.zeros(3)
    wd_prev = np.zeros(3)
    a_prev = -gravity  # the base accelerates upward: gravity on every body
    for i in range(n):
        r = _joint_rotation(rotation[i], axis[i], q[i])
        rot[i] = r
        p = translation[i]
        w_in = _mtv(r, w_prev)
        w[i] = w_in + axis[i] * qd[i]
        wd[i] = _mtv(r, wd_prev) + axis[i] * qdd[i] + _cross(w_in, axis[i] * qd[i])
        a[i] = _mtv(r, a_prev + _cross(wd_prev, p) + _cross(w_prev, _cross(w_prev, p)))
        a_com = a[i] + _cross(wd[i], com[i]) + _cross(w[i], _cross(w[i], com[i]))
        force[i] = mass[i] * a_com
        torque[i] = _mv(inertia[i], wd[i]) + _cross(w[i], _mv(inertia[i], w[i]))
        w_prev, wd_prev, a_prev = w[i], wd[i], a[i]
    tau = np.empty(n)
    f_next = np.zeros(3)  # force of body i + 1 on body i, in frame i
    n_next = np.zeros(3)
    for i in range(n - 1, -1, -1):
        f = force[i] + f_next
        m = torque[i] + _cross(com[i], force[i]) + n_next
        tau[i] = m[0] * axis[i][0] + m[1] * axis[i][1] + m[2] * axis[i][2]
        # into frame i - 1 for the body before it
        f_next = _mv(rot[i], f)
        n_next = _mv(rot[i], m) + _cross(translation[i], f_next)
    return tau


@jit
def nonlinear_effects(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                      com: FloatArray, inertia: FloatArray, gravity: FloatArray,
                      q: FloatArray, qd: FloatArray) -> FloatArray:
    """C(q, q') q' + G(q)."""
    return inverse_dynamics(rotation, translation, axis, mass, com, inertia, gravity, q, qd, np.zeros(q.shape[0]))


@jit
def gravity_torque(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                   com: FloatArray, inertia: FloatArray, gravity: FloatArray, q: FloatArray) -> FloatArray:
    """G(q)."""
    zero = np.zeros(q.shape[0])
    return inverse_dynamics(rotation, translation, axis, mass, com, inertia, gravity, q, zero, zero)


@jit
def mass_matrix(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                com: FloatArray, inertia: FloatArray, q: FloatArray) -> FloatArray:
    """M(q): column j is the inverse dynamics of q'' = e_j with q' = 0 and no gravity."""
    n = q.shape[0]
    out = np.empty((n, n))
    zero, no_gravity = np.zeros(n), np.zeros(3)
    for j in range(n):
        unit = np.zeros(n)
        unit[j] = 1.0
        out[:, j] = inverse_dynamics(rotation, translation, axis, mass, com, inertia, no_gravity, q, zero, unit)
    for i in range(n):  # exactly symmetric: the mean of the two rounded halves
        for j in range(i + 1, n):
            mean = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = mean
            out[j, i] = mean
    return out


@jit
def cholesky_solve(m: FloatArray, b: FloatArray) -> FloatArray:
    """x with m x = b for a symmetric positive definite m (Cholesky, no pivoting)."""
    n = b.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = m[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = math.sqrt(s) if i == j else s / low[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= low[k, i] * x[k]
        x[i] = s / low[i, i]
    return x


@jit
def forward_dynamics(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                     com: FloatArray, inertia: FloatArray, gravity: FloatArray,
                     q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
    """q'' = M(q)^-1 (tau - C(q, q') q' - G(q))."""
    m = mass_matrix(rotation, translation, axis, mass, com, inertia, q)
    bias = nonlinear_effects(rotation, translation, axis, mass, com, inertia, gravity, q, qd)
    return cholesky_solve(m, tau - bias)


@jit
def joint_frames(rotation: FloatArray, translation: FloatArray, axis: FloatArray,
                 q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Forward kinematics: each joint frame's orientation (n, 3, 3) and origin (n, 3) in the base frame."""
    n = q.shape[0]
    orientation = np.empty((n, 3, 3))
    origin = np.empty((n, 3))
    r_prev = np.eye(3)
    p_prev = np.zeros(3)
    for i in range(n):
        p_prev = p_prev + _mv(r_prev, translation[i])
        local = _joint_rotation(rotation[i], axis[i], q[i])
        r_now = np.empty((3, 3))
        for a in range(3):
            for b in range(3):
                r_now[a, b] = r_prev[a, 0] * local[0, b] + r_prev[a, 1] * local[1, b] + r_prev[a, 2] * local[2, b]
        orientation[i] = r_now
        origin[i] = p_prev
        r_prev = r_now
    return orientation, origin


@jit
def potential_energy(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                     com: FloatArray, gravity: FloatArray, q: FloatArray) -> float:
    """P(q) = -sum m_i g . p_ci, so that G(q) = dP/dq."""
    orientation, origin = joint_frames(rotation, translation, axis, q)
    total = 0.0
    for i in range(q.shape[0]):
        centre = origin[i] + _mv(orientation[i], com[i])
        total -= mass[i] * (gravity[0] * centre[0] + gravity[1] * centre[1] + gravity[2] * centre[2])
    return total


# ---- reading a URDF ------------------------------------------------------------------

# Pinocchio's revolute joints about a frame axis: bounded (URDF "revolute") and unbounded
# ("continuous", which Pinocchio represents by (cos q, sin q); here q is the angle alike).
_REVOLUTE_AXES = {f"JointModel{kind}{axis}": unit for kind in ("R", "RUB")
                  for axis, unit in (("X", (1.0, 0.0, 0.0)), ("Y", (0.0, 1.0, 0.0)), ("Z", (0.0, 0.0, 1.0)))}
_UNALIGNED = ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned")


def load_urdf(path: str | Path) -> Chain:
    """The chain of the URDF at ``path``; a :class:`UrdfError` (one line) if it is not one we can run."""
    path = Path(path)
    return chain_from_model(model_from_urdf(read_urdf(path), path), path)


def read_urdf(path: str | Path) -> str:
    """The text of the URDF at ``path``; a :class:`UrdfError` (one line) when it cannot be read."""
    try:
        return Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise UrdfError(path, f"cannot be read ({reason or exc})") from None


def model_from_urdf(text: str, where: str | Path) -> object:
    """Pinocchio's ``Model`` of the URDF ``text`` (``where`` names it in errors); a one-line
    :class:`UrdfError` when urdfdom cannot parse it."""
    import pinocchio as pin  # a heavy import: only where an arm is read

    with _stderr_captured() as said:
        try:
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as exc:
            failure = str(exc).strip().splitlines()[0]
        else:
            failure = ""
    # urdfdom says what is wrong on stderr ("Error:   ..."), and drops an element it cannot
    # parse (a NaN mass leaves the link without inertia) while Pinocchio's parse succeeds.
    reasons = [line.split(":", 1)[1].strip() for line in said() if line.startswith("Error:")]
    if failure or reasons:
        raise UrdfError(where, f"is not a URDF Pinocchio can read: {'; '.join(reasons[:2]) or failure}")
    return model


@contextlib.contextmanager
def _stderr_captured() -> Iterator[Callable[[], list[str]]]:
    """What native code writes to file descriptor 2 meanwhile, as lines (read after the block)."""
    with tempfile.TemporaryFile(mode="w+b") as sink:
        sys.stderr.flush()
        saved = os.dup(2)
        lines: list[str] = []
        try:
            os.dup2(sink.fileno(), 2)
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(sink.read().decode(errors="replace").splitlines())


def chain_from_model(model: object, where: str | Path) -> Chain:
    """The :class:`Chain` of a Pinocchio ``Model`` (``where`` names it in errors)."""
    names: list[str] = []
    rotation, translation, axes, masses, coms, inertias = [], [], [], [], [], []
    for j in range(1, model.njoints):  # type: ignore[attr-defined]  # joint 0 is the universe
        joint = model.joints[j]  # type: ignore[attr-defined]
        name = model.names[j]  # type: ignore[attr-defined]
        kind = joint.shortname()
        if kind in _REVOLUTE_AXES:
            axis = np.array(_REVOLUTE_AXES[kind])
        elif kind in _UNALIGNED:
            axis = np.array(joint.extract().axis, dtype=float)
        else:
            what = {"JointModelFreeFlyer": "floating", "JointModelPlanar": "planar"}.get(
                kind, "prismatic" if kind.startswith("JointModelP") else kind)
            raise UrdfError(where, f"joint {name!r} is {what}; only revolute joints can be simulated")
        if model.parents[j] != j - 1:  # type: ignore[attr-defined]
            raise UrdfError(where, f"joint {name!r} branches off joint {model.names[model.parents[j]]!r}: "  # type: ignore[attr-defined]
                                   "a tree, not a serial chain")
        placement = model.jointPlacements[j]  # type: ignore[attr-defined]
        body = model.inertias[j]  # type: ignore[attr-defined]
        inertia = np.array(body.inertia, dtype=float)
        values = (placement.rotation, placement.translation, axis, body.lever, inertia)
        if not all(np.isfinite(np.asarray(v, dtype=float)).all() for v in values) or not math.isfinite(body.mass):
            raise UrdfError(where, f"joint {name!r} or the body it moves has a value that is not finite")
        if not body.mass > 0.0:
            raise UrdfError(where, f"the body moved by joint {name!r} has no mass (a link without <inertial>?)")
        if np.linalg.eigvalsh(inertia).min() < 0.0:
            raise UrdfError(where, f"the inertia of the body moved by joint {name!r} is not positive semi-definite")
        names.append(name)
        rotation.append(np.array(placement.rotation, dtype=float))
        translation.append(np.array(placement.translation, dtype=float))
        axes.append(axis / np.linalg.norm(axis))
        masses.append(float(body.mass))
        coms.append(np.array(body.lever, dtype=float))
        inertias.append(inertia)
    if not names:
        raise UrdfError(where, "has no revolute joint")
    return Chain(
        name=str(model.name),  # type: ignore[attr-defined]
        joint_names=tuple(names),
        rotation=np.array(rotation), translation=np.array(translation), axis=np.array(axes),
        mass=np.array(masses), com=np.array(coms), inertia=np.array(inertias),
        gravity=np.array(model.gravity.linear, dtype=np.float64),  # type: ignore[attr-defined]
    )
