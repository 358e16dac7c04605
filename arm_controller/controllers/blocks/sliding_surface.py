"""The non-singular fast terminal sliding surface, paper Eqs. 28-31.

    s  = e + c1 sig(e)^alpha + c2 sig(e')^(p/l)                            (Eq. 28)
    O1 = alpha c1 |e|^(alpha - 1),   O2 = (p/l) c2 |e'|^(p/l - 1)          (Eq. 29)

with the signed power sig(x)^a = |x|^a sign(x). O2 vanishes at e' = 0, so the
equivalent control never divides by it: the term O2^-1 e' of Eq. 31 is evaluated as
(l / (p c2)) sig(e')^(2 - p/l), finite everywhere because p/l < 2. This is what makes
the law non-singular. Scalar functions: one joint at a time.
"""

from __future__ import annotations

import math

from arm_sim.jit import jit


def sig(x: float, a: float) -> float:
    """|x|^a sign(x)."""
    return math.copysign(float(abs(x) ** a), x) if x != 0.0 else 0.0


def sliding_surface(e: float, ed: float, c1: float, c2: float, alpha: float, ratio: float) -> float:
    """s of Eq. 28 for one joint; ``ratio`` is p/l."""
    return e + c1 * sig(e, alpha) + c2 * sig(ed, ratio)


def o1(e: float, c1: float, alpha: float) -> float:
    """O1 = alpha c1 |e|^(alpha - 1) (Eq. 29); finite since alpha > 1."""
    return alpha * c1 * float(abs(e) ** (alpha - 1.0))


def o2(ed: float, c2: float, ratio: float) -> float:
    """O2 = (p/l) c2 |e'|^(p/l - 1) (Eq. 29); zero at e' = 0."""
    return ratio * c2 * float(abs(ed) ** (ratio - 1.0))


def o2_inverse_times(ed: float, c2: float, ratio: float) -> float:
    """O2^-1 e' = (l / (p c2)) sig(e')^(2 - p/l), the non-singular form (never divides by O2)."""
    return sig(ed, 2.0 - ratio) / (ratio * c2)


@jit
def surface_terms(
    e: float, ed: float, c1: float, c2: float, alpha: float, ratio: float
) -> tuple[float, float, float]:
    """``(s, O2^-1 (1 + O1) e', O2)`` for one joint in one pass (the per-step hot path).

    The same quantities as :func:`sliding_surface`, :func:`o1`, :func:`o2_inverse_times`
    and :func:`o2`, sharing the powers: sig(x)^a = x |x|^(a-1). At e' = 0 the
    non-singular term is 0 and O2 is 0; nothing divides by O2.
    """
    pe = abs(e) ** (alpha - 1.0)  # |e|^(alpha-1), finite: alpha > 1
    s = e + c1 * e * pe
    if ed != 0.0:
        aed = abs(ed)
        ped = aed ** (ratio - 1.0)  # |e'|^(p/l - 1)
        s += c2 * ed * ped
        o2_value = ratio * c2 * ped
        inverse = ed * aed ** (1.0 - ratio) / (ratio * c2)  # (l/(p c2)) sig(e')^(2 - p/l)
    else:
        o2_value = inverse = 0.0
    return s, inverse * (1.0 + alpha * c1 * pe), o2_value
