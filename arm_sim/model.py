"""The rigid-body model of an arm as one parameter vector: the paper's closed form or a URDF's chain.

An arm is :class:`~arm_sim.dynamics.ArmParameters`: with ``model_urdf`` empty it is the
paper's two-link arm (Table 1) in the closed form of :mod:`arm_sim.dynamics`; with a
URDF it is the serial chain :mod:`arm_sim.chain` reads, of any number of joints.
:func:`pack` makes of either, scaled by a factor (the plant's 1 + e, a law's 1), the
float vector that the compiled :func:`mass_and_bias` and :func:`solve` take, so the
plant, the model-based laws and the batch engine use one nominal-model code path:

    [kind, joints, a, b, d, g1, g2]                         kind CLOSED_FORM (joints 2)
    [kind, joints, rotation, translation, axis, mass, com, inertia, gravity]   kind CHAIN

A URDF of two joints whose M, C and G are of the closed form's shape (the paper's arm as
``urdf/two_link.urdf``, any planar two-link arm so drawn) is packed as the closed form with
the URDF's coefficients, checked at load against the chain (:func:`closed_form_of`;
``model_closed_form: false`` keeps the chain).

The chain's masses and inertias are multiplied by the factor: M, C and G are linear in
them, so the scaled chain is ``factor * (M0, C0, G0)``, as :class:`~arm_sim.dynamics.ScaledModel`
is for the closed form.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt

from arm_sim import chain as chains
from arm_sim.dynamics import ArmParameters, model_terms, solve2
from arm_sim.jit import jit
from arm_sim.params import ConfigError

FloatArray = npt.NDArray[np.float64]

CLOSED_FORM, CHAIN = 0, 1
HEADER = 2  # kind, joints
PAPER_JOINTS = 2
URDF_KEY = "model_urdf"  # the parameter (ArmParameters.model_urdf) errors name


def urdf_path(text: str) -> Path:
    """The file ``model_urdf`` names: a path as given, else a file of the package's ``urdf/`` directory."""
    given = Path(text).expanduser()
    if given.is_absolute() or given.exists():
        return given
    for root in (Path(__file__).resolve().parents[1] / "urdf", Path(sys.prefix) / "share" / "arm_controller" / "urdf"):
        if (root / given).exists():
            return root / given
    raise ConfigError(URDF_KEY, f"got {text!r}: no such file (a path, or a file name in the package's urdf/)")


@functools.lru_cache(maxsize=16)
def _load(text: str) -> chains.Chain:
    try:
        return chains.load_urdf(urdf_path(text))
    except ConfigError as exc:  # the chain's errors name 'urdf' (the plant node's parameter): name ours
        raise ConfigError(URDF_KEY, exc.message) from None


def chain_of(arm: ArmParameters) -> chains.Chain | None:
    """The arm's chain (read once per process), or None for the paper's closed form."""
    return _load(arm.model_urdf) if arm.model_urdf else None


def joints(arm: ArmParameters) -> int:
    """The number of joints of the arm."""
    found = chain_of(arm)
    return PAPER_JOINTS if found is None else found.n_joints


def joint_names(arm: ArmParameters) -> tuple[str, ...] | None:
    """The URDF's joint names in chain order (None for the closed form, whose joints the config names)."""
    found = chain_of(arm)
    return None if found is None else found.joint_names


CLOSED_FORM_STATES = 64  # states at which a URDF's chain must equal the closed form to use it
CLOSED_FORM_TOLERANCE = 1e-12  # relative to the largest |M| or |C q' + G| met


@functools.lru_cache(maxsize=16)
def _closed_form_of(text: str) -> FloatArray | None:
    """The closed form's coefficients ``[a, b, d, g1, g2]`` (:func:`arm_sim.dynamics.model_terms`) of
    the URDF ``text`` names, or None when its M, C and G are not of that form.

    Two revolute joints about parallel axes, gravity across them, each link's centre of mass on
    the line the closed form assumes: then d = M22, b = M12(q2 = 0) - d, a = M11(q2 = 0) - 2 b,
    g2 = G2(0) and g1 = G1(0) - g2. Not assumed but checked: M and C q' + G of the chain and
    of the closed form agree at :data:`CLOSED_FORM_STATES` states (seeded, |q| <= pi,
    |q'| <= 10 rad/s) to :data:`CLOSED_FORM_TOLERANCE` of the largest value met."""
    found = _load(text)
    if found.n_joints != PAPER_JOINTS:
        return None
    rot, trans, axis, mass, com, inertia, gravity = found.arrays
    zero = np.zeros(PAPER_JOINTS)
    m0 = chains.mass_matrix(rot, trans, axis, mass, com, inertia, zero)
    g0 = chains.gravity_torque(rot, trans, axis, mass, com, inertia, gravity, zero)
    d = m0[1, 1]
    b = m0[0, 1] - d
    coefficients = np.array([m0[0, 0] - 2.0 * b, b, d, g0[0] - g0[1], g0[1]])
    rng = np.random.default_rng(0)
    worst, scale = 0.0, 0.0
    for _ in range(CLOSED_FORM_STATES):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-10.0, 10.0, 2)
        m11, m12, m22, n1, n2 = model_terms(coefficients, q[0], q[1], v[0], v[1])
        chain_m = chains.mass_matrix(rot, trans, axis, mass, com, inertia, q)
        chain_n = chains.nonlinear_effects(rot, trans, axis, mass, com, inertia, gravity, q, v)
        closed = np.array([m11, m12, m12, m22, n1, n2])
        exact = np.concatenate([chain_m.ravel(), chain_n])
        worst = max(worst, float(np.max(np.abs(closed - exact))))
        scale = max(scale, float(np.max(np.abs(exact))))
    return coefficients if worst <= CLOSED_FORM_TOLERANCE * scale else None


def closed_form_of(arm: ArmParameters) -> FloatArray | None:
    """The closed form's coefficients of the arm's URDF when it uses them (``model_closed_form``
    and a URDF of that form: :func:`_closed_form_of`), else None (no URDF, or the chain)."""
    if not arm.model_urdf or not arm.model_closed_form:
        return None
    return _closed_form_of(arm.model_urdf)


def pack(arm: ArmParameters, factor: float = 1.0) -> FloatArray:
    """The model vector of ``factor`` times the arm's M, C and G (layout in the module docstring)."""
    found = chain_of(arm)
    if found is None:
        return np.concatenate([[CLOSED_FORM, PAPER_JOINTS], arm.scaled(factor).coefficients])
    closed = closed_form_of(arm)
    if closed is not None:  # the URDF's chain is the closed form's: its coefficients, scaled
        return np.concatenate([[CLOSED_FORM, PAPER_JOINTS], factor * closed])
    n = found.n_joints
    arrays = (found.rotation, found.translation, found.axis, factor * found.mass, found.com,
              factor * found.inertia, found.gravity)
    return np.concatenate([[CHAIN, n], chains.chain_vector(*arrays)])


@jit
def model_joints(m: FloatArray) -> int:
    """The number of joints of a model vector."""
    return int(m[1])


@jit
def chain_arrays(m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
                                        FloatArray]:
    """The :class:`~arm_sim.chain.Chain` arrays of a CHAIN model vector (views, no copy)."""
    n = int(m[1])
    r, t, a, ms, c, i, g = chains.vector_layout(n, HEADER)
    rotation, translation, axis = m[r:t].reshape((n, 3, 3)), m[t:a].reshape((n, 3)), m[a:ms].reshape((n, 3))
    mass, com, inertia, gravity = m[ms:c], m[c:i].reshape((n, 3)), m[i:g].reshape((n, 3, 3)), m[g:g + 3]
    return rotation, translation, axis, mass, com, inertia, gravity


@jit
def _closed_form(m: FloatArray, q: FloatArray, v: FloatArray, mass: FloatArray,
                 bias: FloatArray) -> tuple[float, float, float, float, float]:
    """The closed form's M and bias into ``mass`` and ``bias``, and returned as (M11, M12, M22, n1, n2)."""
    m11, m12, m22, n1, n2 = model_terms(m[HEADER:], q[0], q[1], v[0], v[1])
    mass[0, 0], mass[0, 1], mass[1, 0], mass[1, 1] = m11, m12, m12, m22
    bias[0], bias[1] = n1, n2
    return m11, m12, m22, n1, n2


@jit
def work_size(m: FloatArray) -> int:
    """The floats of the ``work`` array that :func:`mass_and_bias` and :func:`solve` take for model
    vector ``m`` (none for the closed form): the caller's scratch, allocated once, not per call."""
    if m[0] == CLOSED_FORM:
        return 0
    return chains.work_size(int(m[1]))  # type: ignore[no-any-return]


@jit
def mass_and_bias(m: FloatArray, q: FloatArray, v: FloatArray, mass: FloatArray, bias: FloatArray,
                  work: FloatArray | None = None) -> None:
    """``mass`` (n x n) = M(q) and ``bias`` (n) = C(q, q') q' + G(q) of model vector ``m``; ``work``
    (:func:`work_size` floats) is the chain's scratch, allocated per call when not given."""
    if m[0] == CLOSED_FORM:
        _closed_form(m, q, v, mass, bias)
    elif work is None:
        chains.mass_and_bias(m, HEADER, q, v, mass, bias, np.empty(work_size(m)))
    else:
        chains.mass_and_bias(m, HEADER, q, v, mass, bias, work)  # the chain's vector at m[HEADER:]


@jit
def solve(m: FloatArray, mass: FloatArray, r: FloatArray, out: FloatArray, work: FloatArray | None = None) -> None:
    """``out`` = M^-1 r for the M of :func:`mass_and_bias` (Cramer's rule for the closed form, else
    Cholesky, its factor in ``work`` as for :func:`mass_and_bias`)."""
    if m[0] == CLOSED_FORM:
        out[0], out[1] = solve2(mass[0, 0], mass[0, 1], mass[1, 1], r[0], r[1])
    elif work is None:
        chains.cholesky_solve_into(mass, r, np.empty(work_size(m)), out)
    else:
        chains.cholesky_solve_into(mass, r, work, out)


@jit
def mass_bias_solved(m: FloatArray, q: FloatArray, v: FloatArray, mass: FloatArray, bias: FloatArray,
                     solved: FloatArray, work: FloatArray) -> None:
    """:func:`mass_and_bias` and then ``solved`` = M^-1 bias (:func:`solve`), the same numbers in one
    call: the closed form solves from the values it just computed, not from ``mass`` and ``bias``."""
    if m[0] == CLOSED_FORM:
        m11, m12, m22, n1, n2 = _closed_form(m, q, v, mass, bias)
        solved[0], solved[1] = solve2(m11, m12, m22, n1, n2)
        return
    chains.mass_and_bias(m, HEADER, q, v, mass, bias, work)
    chains.cholesky_solve_into(mass, bias, work, solved)


@jit
def multiply(mass: FloatArray, u: FloatArray, out: FloatArray, sign: float) -> None:
    """``out`` = sign * M u, each row summed left to right (for two joints: m_i1 u_1 + m_i2 u_2)."""
    n = u.shape[0]
    for i in range(n):
        total = mass[i, 0] * u[0]
        for j in range(1, n):
            total += mass[i, j] * u[j]
        out[i] = sign * total


@jit
def potential_energy(m: FloatArray, q: FloatArray) -> float:
    """P(q) of a CHAIN model vector, with G = dP/dq (:func:`arm_sim.chain.potential_energy`)."""
    rotation, translation, axis, body, com, _, gravity = chain_arrays(m)
    return chains.potential_energy(rotation, translation, axis, body, com, gravity, q)  # type: ignore[no-any-return]
