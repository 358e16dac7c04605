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
* :func:`mass_matrix`, the composite-rigid-body algorithm (Featherstone 2008, Sec. 6.2);
* :func:`mass_and_bias`, M and C q' + G of one state, its joint rotations computed once
  (what the plant and the laws call every step);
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
def _mv(m: FloatArray, v: FloatArray) -> FloatArray:
    """m v for a 3x3 m (loops: numba's ``@`` needs a BLAS)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = m[i, 0] * v[0] + m[i, 1] * v[1] + m[i, 2] * v[2]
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
def joint_rotations(rotation: FloatArray, axis: FloatArray, q: FloatArray, out: FloatArray) -> None:
    """``out[i]`` = R_i = ``rotation[i] @ Rot(axis[i], q[i])`` (Rodrigues), the orientation of joint
    frame i in frame i - 1 at angle ``q[i]``: :func:`_joint_rotation` without its two arrays."""
    for i in range(q.shape[0]):
        c, s = math.cos(q[i]), math.sin(q[i])
        x, y, z = axis[i, 0], axis[i, 1], axis[i, 2]
        t = 1.0 - c
        r00, r01, r02 = c + x * x * t, x * y * t - z * s, x * z * t + y * s
        r10, r11, r12 = y * x * t + z * s, c + y * y * t, y * z * t - x * s
        r20, r21, r22 = z * x * t - y * s, z * y * t + x * s, c + z * z * t
        f = rotation[i]
        for a in range(3):
            f0, f1, f2 = f[a, 0], f[a, 1], f[a, 2]
            out[i, a, 0] = f0 * r00 + f1 * r10 + f2 * r20
            out[i, a, 1] = f0 * r01 + f1 * r11 + f2 * r21
            out[i, a, 2] = f0 * r02 + f1 * r12 + f2 * r22


@jit
def rnea(rot: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray, com: FloatArray,
         inertia: FloatArray, gravity: FloatArray, qd: FloatArray, qdd: FloatArray, tau: FloatArray) -> None:
    """``tau`` = M q'' + C q' + G by recursive Newton-Euler, the joint rotations ``rot`` given (:func:`_rnea`)."""
    _rnea(rot, translation, axis, mass, com, inertia, gravity, qd, qdd, tau, np.empty((qd.shape[0], 6)))


@jit
def _rnea(rot: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray, com: FloatArray,
          inertia: FloatArray, gravity: FloatArray, qd: FloatArray, qdd: FloatArray, tau: FloatArray,
          work: FloatArray) -> None:
    """``tau`` = M q'' + C q' + G by recursive Newton-Euler, the joint rotations ``rot`` given
    (:func:`joint_rotations`). Scalar arithmetic on a few work arrays: the hot path of every arm.

    Forward, in frame i: w_i = R_i^T w_i-1 + z_i q'_i, w'_i = R_i^T w'_i-1 + z_i q''_i + (R_i^T w_i-1) x z_i q'_i,
    a_i = R_i^T (a_i-1 + w'_i-1 x p_i + w_i-1 x (w_i-1 x p_i)), a_0 = -g; the body's force
    f_i = m_i (a_i + w'_i x c_i + w_i x (w_i x c_i)) and moment I_i w'_i + w_i x I_i w_i.
    Backward: the moments about frame i's origin, tau_i = z_i . n_i, carried to frame i - 1."""
    n = qd.shape[0]
    # work (n x 6), per body: its force and its moment about its frame's origin
    w0, w1, w2 = 0.0, 0.0, 0.0
    d0, d1, d2 = 0.0, 0.0, 0.0
    a0, a1, a2 = -gravity[0], -gravity[1], -gravity[2]
    for i in range(n):
        r = rot[i]
        p0, p1, p2 = translation[i, 0], translation[i, 1], translation[i, 2]
        # the origin's acceleration, in frame i - 1: a + w' x p + w x (w x p)
        u0, u1, u2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
        b0 = a0 + (d1 * p2 - d2 * p1) + (w1 * u2 - w2 * u1)
        b1 = a1 + (d2 * p0 - d0 * p2) + (w2 * u0 - w0 * u2)
        b2 = a2 + (d0 * p1 - d1 * p0) + (w0 * u1 - w1 * u0)
        a0 = r[0, 0] * b0 + r[1, 0] * b1 + r[2, 0] * b2
        a1 = r[0, 1] * b0 + r[1, 1] * b1 + r[2, 1] * b2
        a2 = r[0, 2] * b0 + r[1, 2] * b1 + r[2, 2] * b2
        # angular velocity and acceleration into frame i
        v0 = r[0, 0] * w0 + r[1, 0] * w1 + r[2, 0] * w2
        v1 = r[0, 1] * w0 + r[1, 1] * w1 + r[2, 1] * w2
        v2 = r[0, 2] * w0 + r[1, 2] * w1 + r[2, 2] * w2
        e0 = r[0, 0] * d0 + r[1, 0] * d1 + r[2, 0] * d2
        e1 = r[0, 1] * d0 + r[1, 1] * d1 + r[2, 1] * d2
        e2 = r[0, 2] * d0 + r[1, 2] * d1 + r[2, 2] * d2
        z0, z1, z2 = axis[i, 0], axis[i, 1], axis[i, 2]
        s0, s1, s2 = z0 * qd[i], z1 * qd[i], z2 * qd[i]
        w0, w1, w2 = v0 + s0, v1 + s1, v2 + s2
        d0 = e0 + z0 * qdd[i] + (v1 * s2 - v2 * s1)
        d1 = e1 + z1 * qdd[i] + (v2 * s0 - v0 * s2)
        d2 = e2 + z2 * qdd[i] + (v0 * s1 - v1 * s0)
        # the centre of mass's acceleration and the body's force and moment
        c0, c1, c2 = com[i, 0], com[i, 1], com[i, 2]
        u0, u1, u2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
        m = mass[i]
        f0 = m * (a0 + (d1 * c2 - d2 * c1) + (w1 * u2 - w2 * u1))
        f1 = m * (a1 + (d2 * c0 - d0 * c2) + (w2 * u0 - w0 * u2))
        f2 = m * (a2 + (d0 * c1 - d1 * c0) + (w0 * u1 - w1 * u0))
        j = inertia[i]
        h0 = j[0, 0] * w0 + j[0, 1] * w1 + j[0, 2] * w2
        h1 = j[1, 0] * w0 + j[1, 1] * w1 + j[1, 2] * w2
        h2 = j[2, 0] * w0 + j[2, 1] * w1 + j[2, 2] * w2
        work[i, 0], work[i, 1], work[i, 2] = f0, f1, f2
        # moment about frame i's origin: I w' + w x I w + c x f
        work[i, 3] = (j[0, 0] * d0 + j[0, 1] * d1 + j[0, 2] * d2) + (w1 * h2 - w2 * h1) + (c1 * f2 - c2 * f1)
        work[i, 4] = (j[1, 0] * d0 + j[1, 1] * d1 + j[1, 2] * d2) + (w2 * h0 - w0 * h2) + (c2 * f0 - c0 * f2)
        work[i, 5] = (j[2, 0] * d0 + j[2, 1] * d1 + j[2, 2] * d2) + (w0 * h1 - w1 * h0) + (c0 * f1 - c1 * f0)
    g0, g1, g2 = 0.0, 0.0, 0.0  # force of body i + 1 on body i, in frame i
    k0, k1, k2 = 0.0, 0.0, 0.0  # its moment about frame i's origin
    for i in range(n - 1, -1, -1):
        f0, f1, f2 = work[i, 0] + g0, work[i, 1] + g1, work[i, 2] + g2
        m0, m1, m2 = work[i, 3] + k0, work[i, 4] + k1, work[i, 5] + k2
        tau[i] = m0 * axis[i, 0] + m1 * axis[i, 1] + m2 * axis[i, 2]
        r = rot[i]
        p0, p1, p2 = translation[i, 0], translation[i, 1], translation[i, 2]
        g0 = r[0, 0] * f0 + r[0, 1] * f1 + r[0, 2] * f2
        g1 = r[1, 0] * f0 + r[1, 1] * f1 + r[1, 2] * f2
        g2 = r[2, 0] * f0 + r[2, 1] * f1 + r[2, 2] * f2
        k0 = (r[0, 0] * m0 + r[0, 1] * m1 + r[0, 2] * m2) + (p1 * g2 - p2 * g1)
        k1 = (r[1, 0] * m0 + r[1, 1] * m1 + r[1, 2] * m2) + (p2 * g0 - p0 * g2)
        k2 = (r[2, 0] * m0 + r[2, 1] * m1 + r[2, 2] * m2) + (p0 * g1 - p1 * g0)


@jit
def crba(rot: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray, com: FloatArray,
         inertia: FloatArray, out: FloatArray) -> None:
    """``out`` = M(q) by the composite-rigid-body algorithm, the joint rotations ``rot`` given (:func:`_crba`)."""
    n = axis.shape[0]
    _crba(rot, translation, axis, mass, com, inertia, out, np.empty((n, 4)), np.empty((n, 3, 3)), np.empty((3, 3)))


@jit
def _crba(rot: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray, com: FloatArray,
          inertia: FloatArray, out: FloatArray, hm: FloatArray, jm: FloatArray, rj: FloatArray) -> None:
    """``out`` = M(q) by the composite-rigid-body algorithm (Featherstone, *Rigid Body Dynamics
    Algorithms*, Sec. 6.2), the joint rotations ``rot`` given: exactly symmetric.

    Body i and all after it, as one rigid body in frame i: mass m, first moment h = m c and
    inertia J about the frame's origin, J = I_c + m (|c|^2 E - c c^T); carried to frame i - 1
    (rotation R, origin p): h' = R h + m p, J' = R J R^T + m (|p|^2 E - p p^T)
    + 2 (p . R h) E - p (R h)^T - (R h) p^T. A unit q''_i gives, about frame i's origin, the
    force z_i x h and the moment J z_i; M_ji is z_j . (that moment carried to frame j)."""
    n = axis.shape[0]
    # scratch: hm (n x 4) the composite mass and first moment, jm (n x 3 x 3) its inertia about
    # the frame's origin, rj (3 x 3) R J of the body carried
    for i in range(n):
        m = mass[i]
        c0, c1, c2 = com[i, 0], com[i, 1], com[i, 2]
        cc = c0 * c0 + c1 * c1 + c2 * c2
        hm[i, 0], hm[i, 1], hm[i, 2], hm[i, 3] = m, m * c0, m * c1, m * c2
        for a in range(3):
            for b in range(3):
                jm[i, a, b] = inertia[i, a, b] - m * com[i, a] * com[i, b]
            jm[i, a, a] += m * cc
    for i in range(n - 1, 0, -1):  # add body i's composite to body i - 1's, in frame i - 1
        r = rot[i]
        m = hm[i, 0]
        p0, p1, p2 = translation[i, 0], translation[i, 1], translation[i, 2]
        h0 = r[0, 0] * hm[i, 1] + r[0, 1] * hm[i, 2] + r[0, 2] * hm[i, 3]
        h1 = r[1, 0] * hm[i, 1] + r[1, 1] * hm[i, 2] + r[1, 2] * hm[i, 3]
        h2 = r[2, 0] * hm[i, 1] + r[2, 1] * hm[i, 2] + r[2, 2] * hm[i, 3]
        hm[i - 1, 0] += m
        hm[i - 1, 1] += h0 + m * p0
        hm[i - 1, 2] += h1 + m * p1
        hm[i - 1, 3] += h2 + m * p2
        pp = p0 * p0 + p1 * p1 + p2 * p2
        ph = p0 * h0 + p1 * h1 + p2 * h2
        p = (p0, p1, p2)
        h = (h0, h1, h2)
        for a in range(3):
            for b in range(3):
                rj[a, b] = r[a, 0] * jm[i, 0, b] + r[a, 1] * jm[i, 1, b] + r[a, 2] * jm[i, 2, b]
        for a in range(3):
            for b in range(3):
                jm[i - 1, a, b] += (rj[a, 0] * r[b, 0] + rj[a, 1] * r[b, 1] + rj[a, 2] * r[b, 2]
                                    - m * p[a] * p[b] - p[a] * h[b] - h[a] * p[b])
            jm[i - 1, a, a] += m * pp + 2.0 * ph
    for i in range(n):
        z0, z1, z2 = axis[i, 0], axis[i, 1], axis[i, 2]
        j = jm[i]
        # force z x h and moment J z of a unit q''_i, in frame i
        f0 = z1 * hm[i, 3] - z2 * hm[i, 2]
        f1 = z2 * hm[i, 1] - z0 * hm[i, 3]
        f2 = z0 * hm[i, 2] - z1 * hm[i, 1]
        m0 = j[0, 0] * z0 + j[0, 1] * z1 + j[0, 2] * z2
        m1 = j[1, 0] * z0 + j[1, 1] * z1 + j[1, 2] * z2
        m2 = j[2, 0] * z0 + j[2, 1] * z1 + j[2, 2] * z2
        out[i, i] = m0 * z0 + m1 * z1 + m2 * z2
        for k in range(i, 0, -1):  # into frame k - 1
            r = rot[k]
            p0, p1, p2 = translation[k, 0], translation[k, 1], translation[k, 2]
            g0 = r[0, 0] * f0 + r[0, 1] * f1 + r[0, 2] * f2
            g1 = r[1, 0] * f0 + r[1, 1] * f1 + r[1, 2] * f2
            g2 = r[2, 0] * f0 + r[2, 1] * f1 + r[2, 2] * f2
            n0 = (r[0, 0] * m0 + r[0, 1] * m1 + r[0, 2] * m2) + (p1 * g2 - p2 * g1)
            n1 = (r[1, 0] * m0 + r[1, 1] * m1 + r[1, 2] * m2) + (p2 * g0 - p0 * g2)
            n2 = (r[2, 0] * m0 + r[2, 1] * m1 + r[2, 2] * m2) + (p0 * g1 - p1 * g0)
            f0, f1, f2, m0, m1, m2 = g0, g1, g2, n0, n1, n2
            value = m0 * axis[k - 1, 0] + m1 * axis[k - 1, 1] + m2 * axis[k - 1, 2]
            out[i, k - 1] = value
            out[k - 1, i] = value


@jit
def mass_and_bias(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                  com: FloatArray, inertia: FloatArray, gravity: FloatArray, q: FloatArray, qd: FloatArray,
                  out_mass: FloatArray, out_bias: FloatArray) -> None:
    """``out_mass`` = M(q) (:func:`crba`) and ``out_bias`` = C(q, q') q' + G(q) (:func:`rnea`, q'' = 0),
    the joint rotations computed once for both."""
    n = q.shape[0]
    buf = np.empty(29 * n + 9)  # one allocation for every scratch array (the hot path)
    rot = buf[:9 * n].reshape((n, 3, 3))
    hm = buf[9 * n:13 * n].reshape((n, 4))
    jm = buf[13 * n:22 * n].reshape((n, 3, 3))
    work = buf[22 * n:28 * n].reshape((n, 6))
    zero = buf[28 * n:29 * n]
    rj = buf[29 * n:].reshape((3, 3))
    zero[:] = 0.0
    joint_rotations(rotation, axis, q, rot)
    _crba(rot, translation, axis, mass, com, inertia, out_mass, hm, jm, rj)
    _rnea(rot, translation, axis, mass, com, inertia, gravity, qd, zero, out_bias, work)


@jit
def inverse_dynamics(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                     com: FloatArray, inertia: FloatArray, gravity: FloatArray,
                     q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
    """tau = M(q) q'' + C(q, q') q' + G(q), recursive Newton-Euler over the chain (:func:`rnea`)."""
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    joint_rotations(rotation, axis, q, rot)
    tau = np.empty(n)
    rnea(rot, translation, axis, mass, com, inertia, gravity, qd, qdd, tau)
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
    """M(q), by the composite-rigid-body algorithm (:func:`crba`)."""
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    joint_rotations(rotation, axis, q, rot)
    out = np.empty((n, n))
    crba(rot, translation, axis, mass, com, inertia, out)
    return out


@jit
def cholesky_solve_into(m: FloatArray, b: FloatArray, low: FloatArray, out: FloatArray) -> None:
    """``out`` = x with m x = b for a symmetric positive definite m (Cholesky m = L L^T, no pivoting;
    ``low`` (n x n) is scratch for L). ``out`` holds L^-1 b, then x."""
    n = b.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = m[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = math.sqrt(s) if i == j else s / low[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * out[k]
        out[i] = s / low[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= low[k, i] * out[k]
        out[i] = s / low[i, i]


@jit
def cholesky_solve(m: FloatArray, b: FloatArray) -> FloatArray:
    """x with m x = b for a symmetric positive definite m (:func:`cholesky_solve_into`)."""
    n = b.shape[0]
    out = np.empty(n)
    cholesky_solve_into(m, b, np.empty((n, n)), out)
    return out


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
