"""Rigid-body dynamics of the planar dual-axis arm (paper Section 2, Table 1).

Spong form, ``M(q) q'' + C(q, q') q' + G(q) = tau`` with q1 absolute from the horizontal
and q2 relative to link 1 (see docs/paper-conventions.md):

    M11 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + I1 + I2
    M12 = M21 = m2 (lc2^2 + l1 lc2 cos q2) + I2,   M22 = m2 lc2^2 + I2
    C   = h [[-q2', -(q1' + q2')], [q1', 0]],       h = m2 l1 lc2 sin q2
    G   = [(m1 lc1 + m2 l1) g cos q1 + m2 lc2 g cos(q1 + q2), m2 lc2 g cos(q1 + q2)]

The hot path is :func:`model_terms` over the five coefficients of a :class:`ScaledModel`
(``coefficients``), compiled (:mod:`arm_sim.jit`) and called by the plant, the laws and
the batch engine alike. The numpy functions (``mass_matrix``, ``coriolis``, ``gravity``)
are built on the same code and serve tests and analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit
from arm_sim.params import param

FloatArray = npt.NDArray[np.float64]

_POS = {"minimum": 0.0, "minimum_open": True}


@dataclass(frozen=True)
class ArmParameters:
    """Table 1 of the paper: the nominal (basic) manipulator model."""

    m1: float = field(default=2.0, metadata=param("Mass of link 1 [kg]", **_POS))
    m2: float = field(default=0.85, metadata=param("Mass of link 2 [kg]", **_POS))
    l1: float = field(default=0.35, metadata=param("Length of link 1 [m]", **_POS))
    l2: float = field(default=0.31, metadata=param("Length of link 2 [m]", **_POS))
    lc1: float = field(default=0.175, metadata=param("Centre of mass of link 1 [m]", minimum=0.0))
    lc2: float = field(default=0.155, metadata=param("Centre of mass of link 2 [m]", minimum=0.0))
    i1: float = field(default=61.25e-3, metadata=param("Inertia of link 1 about its CoM [kg m^2]", minimum=0.0))
    i2: float = field(default=20.42e-3, metadata=param("Inertia of link 2 about its CoM [kg m^2]", minimum=0.0))
    g: float = field(default=9.81, metadata=param("Gravity [m/s^2]", minimum=0.0))
    # Another arm: its URDF (arm_sim.model); the fields above then do not apply.
    model_urdf: str = field(default="", metadata=param(
        "URDF of the arm's rigid-body model (a path, or a file name in the package's urdf/); empty: the paper's "
        "two-link arm in closed form from the fields above"))
    model_closed_form: bool = field(default=True, metadata=param(
        "With a URDF of two revolute joints whose M, C and G are the closed form's (checked at load, to 1e-12 "
        "relative at 64 states), evaluate that closed form with the URDF's coefficients (5x faster than the "
        "chain); false: always the chain's algorithms (arm_sim.model)"))

    def scaled(self, factor: float) -> ScaledModel:
        """The model with M, C and G all multiplied by ``factor`` (Delta M = 0.2 M, ...)."""
        return ScaledModel(self, factor)


@dataclass(frozen=True)
class ScaledModel:
    """Precomputed coefficients of ``factor * (M0, C0, G0)`` for the per-step hot path."""

    params: ArmParameters
    factor: float = 1.0
    a: float = field(init=False)  # M11 constant part
    b: float = field(init=False)  # l1 lc2 m2: cos q2 coefficient (x2 in M11, x1 in M12)
    d: float = field(init=False)  # M22 = constant part of M12
    g1: float = field(init=False)  # (m1 lc1 + m2 l1) g
    g2: float = field(init=False)  # m2 lc2 g

    def __post_init__(self) -> None:
        p, k = self.params, self.factor
        set_ = object.__setattr__
        set_(self, "a", k * (p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2) + p.i1 + p.i2))
        set_(self, "b", k * p.m2 * p.l1 * p.lc2)
        set_(self, "d", k * (p.m2 * p.lc2**2 + p.i2))
        set_(self, "g1", k * (p.m1 * p.lc1 + p.m2 * p.l1) * p.g)
        set_(self, "g2", k * p.m2 * p.lc2 * p.g)

    @property
    def coefficients(self) -> FloatArray:
        """``[a, b, d, g1, g2]``, what :func:`model_terms` takes."""
        return np.array([self.a, self.b, self.d, self.g1, self.g2])

    def terms(
        self, q1: float, q2: float, v1: float, v2: float
    ) -> tuple[float, float, float, float, float]:
        """``(M11, M12, M22, n1, n2)`` with ``n = C(q, q') q' + G(q)`` (:func:`model_terms`)."""
        return model_terms(self.coefficients, q1, q2, v1, v2)  # type: ignore[no-any-return]

    def potential_energy(self, q1: float, q2: float) -> float:
        """P(q) with G = dP/dq (heights measured from the shoulder)."""
        return self.g1 * math.sin(q1) + self.g2 * math.sin(q1 + q2)


N_COEFFICIENTS = 5  # a, b, d, g1, g2


@jit
def model_terms(m: FloatArray, q1: float, q2: float, v1: float, v2: float
                ) -> tuple[float, float, float, float, float]:
    """``(M11, M12, M22, n1, n2)`` with ``n = C(q, q') q' + G(q)``, coefficients ``m = [a, b, d, g1, g2]``."""
    a, b, d, g1, g2 = m[0], m[1], m[2], m[3], m[4]
    c2 = math.cos(q2)
    h = b * math.sin(q2)
    m12 = d + b * c2
    g12 = g2 * math.cos(q1 + q2)
    # C q' = h [-(2 q1' q2' + q2'^2), q1'^2]
    n1 = -h * (2.0 * v1 + v2) * v2 + g1 * math.cos(q1) + g12
    n2 = h * v1 * v1 + g12
    return a + 2.0 * b * c2, m12, d, n1, n2


@jit
def solve2(m11: float, m12: float, m22: float, r1: float, r2: float) -> tuple[float, float]:
    """``M^-1 r`` for a symmetric 2x2 ``M`` (Cramer's rule)."""
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det


def mass_matrix(model: ScaledModel, q: npt.ArrayLike) -> FloatArray:
    """M(q), 2x2."""
    q1, q2 = np.asarray(q, dtype=float)
    m11, m12, m22, _, _ = model.terms(float(q1), float(q2), 0.0, 0.0)
    return np.array([[m11, m12], [m12, m22]])


def coriolis(model: ScaledModel, q: npt.ArrayLike, qdot: npt.ArrayLike) -> FloatArray:
    """C(q, q'), 2x2, the Christoffel-symbol form for which M' - 2C is skew-symmetric."""
    q2 = float(np.asarray(q, dtype=float)[1])
    v1, v2 = (float(x) for x in np.asarray(qdot, dtype=float))
    h = model.b * math.sin(q2)
    return np.array([[-h * v2, -h * (v1 + v2)], [h * v1, 0.0]])


def gravity(model: ScaledModel, q: npt.ArrayLike) -> FloatArray:
    """G(q), 2-vector."""
    q1, q2 = (float(x) for x in np.asarray(q, dtype=float))
    g12 = model.g2 * math.cos(q1 + q2)
    return np.array([model.g1 * math.cos(q1) + g12, g12])


def kinetic_energy(model: ScaledModel, q: npt.ArrayLike, qdot: npt.ArrayLike) -> float:
    """0.5 q'^T M(q) q'."""
    v = np.asarray(qdot, dtype=float)
    return float(0.5 * v @ mass_matrix(model, q) @ v)
