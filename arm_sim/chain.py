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

from arm_sim.jit import jit, jit_boundary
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


@jit_boundary
def joint_rotations(chain: FloatArray, at: int, q: FloatArray, scratch: FloatArray) -> None:
    """R_i = ``rotation[i] @ Rot(axis[i], q[i])`` (Rodrigues), the orientation of joint frame i in
    frame i - 1 at angle ``q[i]``, into ``scratch[9 i:9 i + 9]``: :func:`_joint_rotation` without
    its two arrays. ``chain[at:]`` is the chain's vector (:func:`chain_vector`)."""
    R, _, A, _, _, _, _ = vector_layout(q.shape[0], at)
    for i in range(q.shape[0]):
        c, s = math.cos(q[i]), math.sin(q[i])
        x, y, z = chain[A + 3 * i], chain[A + 3 * i + 1], chain[A + 3 * i + 2]
        t = 1.0 - c
        if x == 0.0 and y == 0.0 and z == 1.0:  # the URDF's usual axis: Rodrigues' products by 0 and 1 left out
            r22 = c + t  # (c + z z t rounds, so not always 1)
            o = 9 * i
            for a in range(3):
                f0, f1, f2 = chain[R + o + 3 * a], chain[R + o + 3 * a + 1], chain[R + o + 3 * a + 2]
                scratch[o + 3 * a] = f0 * c + f1 * s
                scratch[o + 3 * a + 1] = f1 * c - f0 * s
                scratch[o + 3 * a + 2] = f2 * r22
            continue
        r00, r01, r02 = c + x * x * t, x * y * t - z * s, x * z * t + y * s
        r10, r11, r12 = y * x * t + z * s, c + y * y * t, y * z * t - x * s
        r20, r21, r22 = z * x * t - y * s, z * y * t + x * s, c + z * z * t
        o = 9 * i
        for a in range(3):
            f0, f1, f2 = chain[R + o + 3 * a], chain[R + o + 3 * a + 1], chain[R + o + 3 * a + 2]
            scratch[o + 3 * a] = f0 * r00 + f1 * r10 + f2 * r20
            scratch[o + 3 * a + 1] = f0 * r01 + f1 * r11 + f2 * r21
            scratch[o + 3 * a + 2] = f0 * r02 + f1 * r12 + f2 * r22


@jit
def carried(chain: FloatArray, T: int, scratch: FloatArray, i: int, f0: float, f1: float, f2: float,
            m0: float, m1: float, m2: float) -> tuple[float, float, float, float, float, float]:
    """A force f and a moment m about frame i's origin, in frame i, carried into frame i - 1:
    R_i f and R_i m + p_i x R_i f (R_i in ``scratch[9 i:]``, p_i at ``chain[T + 3 i]``)."""
    o = 9 * i
    p0, p1, p2 = chain[T + 3 * i], chain[T + 3 * i + 1], chain[T + 3 * i + 2]
    g0 = scratch[o] * f0 + scratch[o + 1] * f1 + scratch[o + 2] * f2
    g1 = scratch[o + 3] * f0 + scratch[o + 4] * f1 + scratch[o + 5] * f2
    g2 = scratch[o + 6] * f0 + scratch[o + 7] * f1 + scratch[o + 8] * f2
    n0 = (scratch[o] * m0 + scratch[o + 1] * m1 + scratch[o + 2] * m2) + (p1 * g2 - p2 * g1)
    n1 = (scratch[o + 3] * m0 + scratch[o + 4] * m1 + scratch[o + 5] * m2) + (p2 * g0 - p0 * g2)
    n2 = (scratch[o + 6] * m0 + scratch[o + 7] * m1 + scratch[o + 8] * m2) + (p0 * g1 - p1 * g0)
    return g0, g1, g2, n0, n1, n2


@jit_boundary
def _rnea(chain: FloatArray, at: int, qd: FloatArray, qdd: FloatArray, accelerated: bool, tau: FloatArray,
          scratch: FloatArray) -> None:
    """``tau`` = M q'' + C q' + G by recursive Newton-Euler, the joint rotations ``rot`` given
    (:func:`joint_rotations`, in ``scratch``). Scalar arithmetic: the hot path of every arm.
    ``chain[at:]`` is the chain's vector (:func:`chain_vector`), ``scratch`` (:data:`SCRATCH` n)
    holds the joint rotations (``scratch[9 i + 3 a + b]`` is R_i[a, b]) and the work: one array and
    offsets, as every view (a slice, a ``reshape``) costs numba 25-50 ns, more than a body's
    arithmetic. Without ``accelerated``, q'' = 0 (``qdd`` not read).

    Forward, in frame i: w_i = R_i^T w_i-1 + z_i q'_i, w'_i = R_i^T w'_i-1 + z_i q''_i + (R_i^T w_i-1) x z_i q'_i,
    a_i = R_i^T (a_i-1 + w'_i-1 x p_i + w_i-1 x (w_i-1 x p_i)), a_0 = -g; the body's force
    f_i = m_i (a_i + w'_i x c_i + w_i x (w_i x c_i)) and moment I_i w'_i + w_i x I_i w_i.
    Backward: the moments about frame i's origin, tau_i = z_i . n_i, carried to frame i - 1."""
    n = qd.shape[0]
    _, T, A, MS, CM, IN, G = vector_layout(n, at)
    WK = 22 * n  # work (6 per body): its force and its moment about its frame's origin
    w0, w1, w2 = 0.0, 0.0, 0.0
    d0, d1, d2 = 0.0, 0.0, 0.0
    a0, a1, a2 = -chain[G], -chain[G + 1], -chain[G + 2]
    for i in range(n):
        o = 9 * i
        p0, p1, p2 = chain[T + 3 * i], chain[T + 3 * i + 1], chain[T + 3 * i + 2]
        # the origin's acceleration, in frame i - 1: a + w' x p + w x (w x p)
        u0, u1, u2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
        b0 = a0 + (d1 * p2 - d2 * p1) + (w1 * u2 - w2 * u1)
        b1 = a1 + (d2 * p0 - d0 * p2) + (w2 * u0 - w0 * u2)
        b2 = a2 + (d0 * p1 - d1 * p0) + (w0 * u1 - w1 * u0)
        a0 = scratch[o] * b0 + scratch[o + 3] * b1 + scratch[o + 6] * b2
        a1 = scratch[o + 1] * b0 + scratch[o + 4] * b1 + scratch[o + 7] * b2
        a2 = scratch[o + 2] * b0 + scratch[o + 5] * b1 + scratch[o + 8] * b2
        # angular velocity and acceleration into frame i
        v0 = scratch[o] * w0 + scratch[o + 3] * w1 + scratch[o + 6] * w2
        v1 = scratch[o + 1] * w0 + scratch[o + 4] * w1 + scratch[o + 7] * w2
        v2 = scratch[o + 2] * w0 + scratch[o + 5] * w1 + scratch[o + 8] * w2
        e0 = scratch[o] * d0 + scratch[o + 3] * d1 + scratch[o + 6] * d2
        e1 = scratch[o + 1] * d0 + scratch[o + 4] * d1 + scratch[o + 7] * d2
        e2 = scratch[o + 2] * d0 + scratch[o + 5] * d1 + scratch[o + 8] * d2
        z0, z1, z2 = chain[A + 3 * i], chain[A + 3 * i + 1], chain[A + 3 * i + 2]
        qdd_i = qdd[i] if accelerated else 0.0
        s0, s1, s2 = z0 * qd[i], z1 * qd[i], z2 * qd[i]
        w0, w1, w2 = v0 + s0, v1 + s1, v2 + s2
        d0 = e0 + z0 * qdd_i + (v1 * s2 - v2 * s1)
        d1 = e1 + z1 * qdd_i + (v2 * s0 - v0 * s2)
        d2 = e2 + z2 * qdd_i + (v0 * s1 - v1 * s0)
        # the centre of mass's acceleration and the body's force and moment
        c0, c1, c2 = chain[CM + 3 * i], chain[CM + 3 * i + 1], chain[CM + 3 * i + 2]
        u0, u1, u2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
        m = chain[MS + i]
        f0 = m * (a0 + (d1 * c2 - d2 * c1) + (w1 * u2 - w2 * u1))
        f1 = m * (a1 + (d2 * c0 - d0 * c2) + (w2 * u0 - w0 * u2))
        f2 = m * (a2 + (d0 * c1 - d1 * c0) + (w0 * u1 - w1 * u0))
        j00, j01, j02 = chain[IN + o], chain[IN + o + 1], chain[IN + o + 2]
        j10, j11, j12 = chain[IN + o + 3], chain[IN + o + 4], chain[IN + o + 5]
        j20, j21, j22 = chain[IN + o + 6], chain[IN + o + 7], chain[IN + o + 8]
        h0 = j00 * w0 + j01 * w1 + j02 * w2
        h1 = j10 * w0 + j11 * w1 + j12 * w2
        h2 = j20 * w0 + j21 * w1 + j22 * w2
        scratch[WK + 6 * i], scratch[WK + 6 * i + 1], scratch[WK + 6 * i + 2] = f0, f1, f2
        # moment about frame i's origin: I w' + w x I w + c x f
        scratch[WK + 6 * i + 3] = (j00 * d0 + j01 * d1 + j02 * d2) + (w1 * h2 - w2 * h1) + (c1 * f2 - c2 * f1)
        scratch[WK + 6 * i + 4] = (j10 * d0 + j11 * d1 + j12 * d2) + (w2 * h0 - w0 * h2) + (c2 * f0 - c0 * f2)
        scratch[WK + 6 * i + 5] = (j20 * d0 + j21 * d1 + j22 * d2) + (w0 * h1 - w1 * h0) + (c0 * f1 - c1 * f0)
    g0, g1, g2 = 0.0, 0.0, 0.0  # force of body i + 1 on body i, in frame i
    k0, k1, k2 = 0.0, 0.0, 0.0  # its moment about frame i's origin
    for i in range(n - 1, -1, -1):
        f0, f1, f2 = scratch[WK + 6 * i] + g0, scratch[WK + 6 * i + 1] + g1, scratch[WK + 6 * i + 2] + g2
        m0, m1, m2 = scratch[WK + 6 * i + 3] + k0, scratch[WK + 6 * i + 4] + k1, scratch[WK + 6 * i + 5] + k2
        tau[i] = m0 * chain[A + 3 * i] + m1 * chain[A + 3 * i + 1] + m2 * chain[A + 3 * i + 2]
        g0, g1, g2, k0, k1, k2 = carried(chain, T, scratch, i, f0, f1, f2, m0, m1, m2)


@jit
def _carried_inertia(t0: float, t1: float, t2: float, r0: float, r1: float, r2: float, m: float, pa: float, pb: float,
                     ha: float, hb: float) -> float:
    """Entry (a, b) of the composite inertia carried into the frame before (:func:`_crba`) without its
    diagonal term: (R J)_a . R_b - m p_a p_b - p_a h_b - h_a p_b, with (R J)_a = ``t`` and R_b = ``r``."""
    return t0 * r0 + t1 * r1 + t2 * r2 - m * pa * pb - pa * hb - ha * pb


@jit_boundary
def _crba(chain: FloatArray, at: int, n: int, out: FloatArray, scratch: FloatArray) -> None:
    """``out`` = M(q) by the composite-rigid-body algorithm (Featherstone, *Rigid Body Dynamics
    Algorithms*, Sec. 6.2), the joint rotations given in ``scratch``: exactly symmetric.

    Body i and all after it, as one rigid body in frame i: mass m, first moment h = m c and
    inertia J about the frame's origin, J = I_c + m (|c|^2 E - c c^T); carried to frame i - 1
    (rotation R, origin p): h' = R h + m p, J' = R J R^T + m (|p|^2 E - p p^T)
    + 2 (p . R h) E - p (R h)^T - (R h) p^T. A unit q''_i gives, about frame i's origin, the
    force z_i x h and the moment J z_i; M_ji is z_j . (that moment carried to frame j).
    ``chain``, ``at`` and ``scratch`` as for :func:`_rnea`; ``out`` (n x n) is M."""
    _, T, A, MS, CM, IN, _ = vector_layout(n, at)
    # scratch after the rotations: HM (4 per body) the composite mass and first moment, JM (9 per
    # body) its inertia about the frame's origin
    HM, JM = 9 * n, 13 * n
    for i in range(n):
        m = chain[MS + i]
        ci, hi, ji, ii = CM + 3 * i, HM + 4 * i, JM + 9 * i, IN + 9 * i
        c0, c1, c2 = chain[ci], chain[ci + 1], chain[ci + 2]
        cc = c0 * c0 + c1 * c1 + c2 * c2
        scratch[hi], scratch[hi + 1], scratch[hi + 2], scratch[hi + 3] = m, m * c0, m * c1, m * c2
        for a in range(3):
            for b in range(3):
                scratch[ji + 3 * a + b] = chain[ii + 3 * a + b] - m * chain[ci + a] * chain[ci + b]
            scratch[ji + 3 * a + a] += m * cc
    for i in range(n - 1, 0, -1):  # add body i's composite to body i - 1's, in frame i - 1
        o, hi, ji, hp, jp = 9 * i, HM + 4 * i, JM + 9 * i, HM + 4 * (i - 1), JM + 9 * (i - 1)
        m = scratch[hi]
        p0, p1, p2 = chain[T + 3 * i], chain[T + 3 * i + 1], chain[T + 3 * i + 2]
        x0, x1, x2 = scratch[hi + 1], scratch[hi + 2], scratch[hi + 3]
        h0 = scratch[o] * x0 + scratch[o + 1] * x1 + scratch[o + 2] * x2
        h1 = scratch[o + 3] * x0 + scratch[o + 4] * x1 + scratch[o + 5] * x2
        h2 = scratch[o + 6] * x0 + scratch[o + 7] * x1 + scratch[o + 8] * x2
        scratch[hp] += m
        scratch[hp + 1] += h0 + m * p0
        scratch[hp + 2] += h1 + m * p1
        scratch[hp + 3] += h2 + m * p2
        pp = p0 * p0 + p1 * p1 + p2 * p2
        ph = p0 * h0 + p1 * h1 + p2 * h2
        d = m * pp + 2.0 * ph
        # R and J in registers (read back from the array after each store, they cost more
        # than the products): R J row by row, then J' += (R J) R^T - m p p^T - p h^T - h p^T
        r00, r01, r02 = scratch[o], scratch[o + 1], scratch[o + 2]
        r10, r11, r12 = scratch[o + 3], scratch[o + 4], scratch[o + 5]
        r20, r21, r22 = scratch[o + 6], scratch[o + 7], scratch[o + 8]
        j00, j01, j02 = scratch[ji], scratch[ji + 1], scratch[ji + 2]
        j10, j11, j12 = scratch[ji + 3], scratch[ji + 4], scratch[ji + 5]
        j20, j21, j22 = scratch[ji + 6], scratch[ji + 7], scratch[ji + 8]
        for a in range(3):  # row a of R J, then row a of J' (unrolled by LLVM: a is known in each copy)
            ra0 = r00 if a == 0 else (r10 if a == 1 else r20)
            ra1 = r01 if a == 0 else (r11 if a == 1 else r21)
            ra2 = r02 if a == 0 else (r12 if a == 1 else r22)
            pa = p0 if a == 0 else (p1 if a == 1 else p2)
            ha = h0 if a == 0 else (h1 if a == 1 else h2)
            t0, t1 = ra0 * j00 + ra1 * j10 + ra2 * j20, ra0 * j01 + ra1 * j11 + ra2 * j21
            t2 = ra0 * j02 + ra1 * j12 + ra2 * j22
            row = jp + 3 * a
            scratch[row] += _carried_inertia(t0, t1, t2, r00, r01, r02, m, pa, p0, ha, h0)
            scratch[row + 1] += _carried_inertia(t0, t1, t2, r10, r11, r12, m, pa, p1, ha, h1)
            scratch[row + 2] += _carried_inertia(t0, t1, t2, r20, r21, r22, m, pa, p2, ha, h2)
            scratch[row + a] += d
    for i in range(n):
        z0, z1, z2 = chain[A + 3 * i], chain[A + 3 * i + 1], chain[A + 3 * i + 2]
        hi, ji = HM + 4 * i, JM + 9 * i
        # force z x h and moment J z of a unit q''_i, in frame i
        f0 = z1 * scratch[hi + 3] - z2 * scratch[hi + 2]
        f1 = z2 * scratch[hi + 1] - z0 * scratch[hi + 3]
        f2 = z0 * scratch[hi + 2] - z1 * scratch[hi + 1]
        m0 = scratch[ji] * z0 + scratch[ji + 1] * z1 + scratch[ji + 2] * z2
        m1 = scratch[ji + 3] * z0 + scratch[ji + 4] * z1 + scratch[ji + 5] * z2
        m2 = scratch[ji + 6] * z0 + scratch[ji + 7] * z1 + scratch[ji + 8] * z2
        out[i, i] = m0 * z0 + m1 * z1 + m2 * z2
        for k in range(i, 0, -1):  # into frame k - 1
            f0, f1, f2, m0, m1, m2 = carried(chain, T, scratch, k, f0, f1, f2, m0, m1, m2)
            ak = A + 3 * (k - 1)
            value = m0 * chain[ak] + m1 * chain[ak + 1] + m2 * chain[ak + 2]
            out[i, k - 1] = value
            out[k - 1, i] = value


@jit
def vector_layout(n: int, at: int) -> tuple[int, int, int, int, int, int, int]:
    """Where a chain's arrays start in its vector (:func:`chain_vector`) placed at ``chain[at:]``:
    rotation (9 n), translation (3 n), axis (3 n), mass (n), com (3 n), inertia (9 n), gravity (3)."""
    return at, at + 9 * n, at + 12 * n, at + 15 * n, at + 16 * n, at + 19 * n, at + 28 * n


@jit
def chain_vector(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                 com: FloatArray, inertia: FloatArray, gravity: FloatArray) -> FloatArray:
    """The chain's arrays in one vector, flat in C order (:func:`vector_layout`): what the model
    vector of :mod:`arm_sim.model` holds, and what the compiled functions read."""
    return np.concatenate((rotation.ravel(), translation.ravel(), axis.ravel(), mass.ravel(), com.ravel(),
                           inertia.ravel(), gravity.ravel()))


SCRATCH = 28  # scratch floats per joint that mass_and_bias's kernels use


@jit
def work_size(n: int) -> int:
    """The floats of the scratch array that :func:`mass_and_bias` and then :func:`cholesky_solve_into`
    use (one after the other: the factor overwrites the joint rotations)."""
    return max(SCRATCH * n, n * n)


@jit_boundary
def mass_and_bias(chain: FloatArray, at: int, q: FloatArray, qd: FloatArray, out_mass: FloatArray,
                  out_bias: FloatArray, scratch: FloatArray) -> None:
    """``out_mass`` = M(q) (:func:`_crba`) and ``out_bias`` = C(q, q') q' + G(q) (:func:`_rnea`, q'' = 0),
    the joint rotations computed once for both; ``chain[at:]`` is the chain's vector (the model
    vector holds it: :func:`arm_sim.model.mass_and_bias`), ``scratch`` has :func:`work_size` floats
    (the caller's: an allocation per call costs more than the rotations)."""
    n = q.shape[0]
    joint_rotations(chain, at, q, scratch)
    _crba(chain, at, n, out_mass, scratch)
    _rnea(chain, at, qd, qd, False, out_bias, scratch)


@jit
def inverse_dynamics(rotation: FloatArray, translation: FloatArray, axis: FloatArray, mass: FloatArray,
                     com: FloatArray, inertia: FloatArray, gravity: FloatArray,
                     q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
    """tau = M(q) q'' + C(q, q') q' + G(q), recursive Newton-Euler over the chain (:func:`_rnea`)."""
    n = q.shape[0]
    chain = chain_vector(rotation, translation, axis, mass, com, inertia, gravity)
    scratch = np.empty(SCRATCH * n)
    joint_rotations(chain, 0, q, scratch)
    tau = np.empty(n)
    _rnea(chain, 0, qd, qdd, True, tau, scratch)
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
    """M(q), by the composite-rigid-body algorithm (:func:`_crba`)."""
    n = q.shape[0]
    chain = chain_vector(rotation, translation, axis, mass, com, inertia, np.zeros(3))
    scratch = np.empty(SCRATCH * n)
    joint_rotations(chain, 0, q, scratch)
    out = np.empty((n, n))
    _crba(chain, 0, n, out, scratch)
    return out


@jit_boundary
def cholesky_solve_into(m: FloatArray, b: FloatArray, low: FloatArray, out: FloatArray) -> None:
    """``out`` = x with m x = b for a symmetric positive definite m (Cholesky m = L L^T, no pivoting;
    ``low`` (n n floats, flat: L[i, k] at i n + k) is scratch for L). ``out`` holds L^-1 b, then x."""
    n = b.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = m[i, j]
            for k in range(j):
                s -= low[i * n + k] * low[j * n + k]
            low[i * n + j] = math.sqrt(s) if i == j else s / low[j * n + j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i * n + k] * out[k]
        out[i] = s / low[i * n + i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= low[k * n + i] * out[k]
        out[i] = s / low[i * n + i]


@jit
def cholesky_solve(m: FloatArray, b: FloatArray) -> FloatArray:
    """x with m x = b for a symmetric positive definite m (:func:`cholesky_solve_into`)."""
    n = b.shape[0]
    out = np.empty(n)
    cholesky_solve_into(m, b, np.empty(n * n), out)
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
