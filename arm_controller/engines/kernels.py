"""The compiled plant and control laws of the batch engine (numba, ``cache=True``).

The pure scalar functions (``trajectories.sinc_derivatives`` and ``minimum_jerk``,
``sliding_surface.surface_terms``, ``dynamics.solve2``) are compiled from their own
source. The rest is a second copy of the math of :mod:`arm_sim.plant` (RK4, friction,
backlash, payload), the references' ``sample``, :mod:`arm_controller.controllers.blocks.measurement`,
:mod:`arm_controller.controllers.blocks.tde`, :mod:`arm_controller.controllers.blocks.rbf` and the laws' ``step``
(:mod:`arm_controller.controllers`: PID and the NFTSMC family), whose state lives in
objects numba does not compile; it is written with the same operations in the same
order. Without ``fastmath`` LLVM neither reorders nor fuses floating-point operations,
and ``math.sin``/``cos``/``exp`` and ``**`` call the same libm as CPython, so every
sample equals the in-process engine's bit for bit (``test/unit/engines/test_batch.py`` checks it for
every law, trajectory, plant switch and law option). The disturbance samples are drawn
beforehand by :class:`arm_sim.disturbance.UniformDisturbance` itself and passed in. The
NN weight norm follows CPython 3.11's ``math.hypot`` step by step (:func:`weight_norm`).

Each run is described by a row of integer parameters (``I_*``) and a row of float
parameters (``F_*``), packed by :mod:`arm_controller.engines.batch`; :func:`simulate` runs
many of them in one parallel loop (``prange`` over runs).

The compiled code is cached on disk (:func:`cache_dir`: ``$NUMBA_CACHE_DIR`` when set,
else ``$XDG_CACHE_HOME/arm_controller/numba`` or ``~/.cache/arm_controller/numba``), so
only the first run on a machine pays for compiling; a cache that cannot be loaded is
discarded and compiled again (:mod:`arm_sim.compile_cache`).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numpy as np
import numpy.typing as npt

from arm_controller import trajectories
from arm_controller.controllers.blocks import sliding_surface
from arm_sim import compile_cache, dynamics

F = TypeVar("F", bound=Callable[..., Any])
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def cache_dir() -> Path:
    """Where the compiled kernels are kept: ``$NUMBA_CACHE_DIR``, else the user's cache directory."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    path = Path(base) / "arm_controller" / "numba"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:  # no writable home (a locked-down CI user): the temporary directory
        path = Path(tempfile.gettempdir()) / "arm_controller-numba"
    return path


compile_cache.configure(cache_dir())  # read when the kernels below are decorated; an unreadable cache is rebuilt


def _jit(fn: F) -> F:
    """``numba.njit`` with the on-disk cache, no fastmath (IEEE order kept), typed for mypy."""
    return cast(F, numba.njit(cache=True, nogil=True)(fn))


# ---------------------------------------------------------------- parameter layout

# Integer parameters of one run.
I_LAW = 0  # LAW_PID or LAW_SLIDING
I_TRAJECTORY = 1  # TRAJ_*
I_DT_NS = 2
I_PAYLOAD = 3  # 0: no payload, else PAYLOAD_SINUSOIDAL or PAYLOAD_SWITCHED
I_REFERENCE_GUESS = 4  # 1: the velocity before a second sample is the reference's
I_TDE = 5
I_TDE_DELAY = 6
I_TDE_CENTRAL = 7
I_NN = 8
I_NN_STATE = 9  # 1: NN inputs [q, q'], 0: [e, e']
I_NN_NODES = 10
I_SATURATION = 11
I_NOISE = 12  # row of the noise array
N_INT = 13

LAW_PID = 0
LAW_SLIDING = 1
TRAJ_PERIODIC = 0
TRAJ_APERIODIC = 1
TRAJ_PICK = 2
PAYLOAD_SINUSOIDAL = 1
PAYLOAD_SWITCHED = 2

# Float parameters of one run.
F_DT = 0
F_PLANT_MODEL = 1  # 5 values: a, b, d, g1, g2 of the true model (arm_sim.dynamics.ScaledModel)
F_VISCOUS = 6
F_COULOMB = 7
F_HALF_WIDTH = 8
F_PAYLOAD_A = 9  # 2 values
F_PAYLOAD_FREQUENCY = 11
F_SWITCHED_TORQUE = 12  # 2 values
F_GRASP = 14
F_RELEASE = 15
F_INITIAL = 16  # 4 values: q1, q2, q1', q2'
F_KP = 20  # PID: 2 values each
F_KI = 22
F_KD = 24
F_LAW_MODEL = 26  # 5 values: the nominal model
F_C1 = 31  # 2 values each
F_C2 = 33
F_ALPHA = 35
F_RATIO = 36
F_GAIN = 37  # 2 values
F_VARPI = 39  # 2 values
F_INV_LAYER = 41
F_NN_LEARNING_RATE = 42
F_NN_LEAKAGE = 43
F_APERIODIC_A = 44  # 2 values
F_PICK = 46  # 2 values
F_PLACE = 48  # 2 values
F_CARRY = 50  # 2 values
F_BACK = 52  # 2 values
F_FILTER_GAIN = 54  # metrics.lowpass: gain and keep = 1 - gain
F_FILTER_KEEP = 55
N_FLOAT = 56

# Columns of a recorded row: arm_controller.engines.inprocess's row layout, then the paper's 7 terms.
RECORD_WIDTH = 30


# ---------------------------------------------------------------- references


# The pure scalar functions are compiled from their own source: one copy of that math.
sinc_derivatives = _jit(trajectories.sinc_derivatives)
minimum_jerk = _jit(trajectories.minimum_jerk)
surface_terms = _jit(sliding_surface.surface_terms)
solve2 = _jit(dynamics.solve2)


@_jit
def reference(kind: int, t: float, fp: FloatArray, out: FloatArray) -> None:
    """qd, qd', qd'' at ``t`` into ``out`` (6 values), as the registered references compute them."""
    if kind == TRAJ_PERIODIC:
        s, c = 0.5 * math.sin(t), 0.5 * math.cos(t)
        out[0], out[1], out[2], out[3], out[4], out[5] = s, c, c, -s, -s, -c
    elif kind == TRAJ_APERIODIC:
        f, d1, d2 = sinc_derivatives(math.pi * t)
        a1, a2 = fp[F_APERIODIC_A], fp[F_APERIODIC_A + 1]
        w, w2 = math.pi, math.pi * math.pi
        out[0], out[1] = a1 * f, a2 * f
        out[2], out[3] = a1 * w * d1, a2 * w * d1
        out[4], out[5] = a1 * w2 * d2, a2 * w2 * d2
    else:
        if t < fp[F_BACK]:
            t0, t1 = fp[F_CARRY], fp[F_CARRY + 1]
            a1, a2, b1, b2 = fp[F_PICK], fp[F_PICK + 1], fp[F_PLACE], fp[F_PLACE + 1]
        else:
            t0, t1 = fp[F_BACK], fp[F_BACK + 1]
            a1, a2, b1, b2 = fp[F_PLACE], fp[F_PLACE + 1], fp[F_PICK], fp[F_PICK + 1]
        x1, v1, c1 = minimum_jerk(t, t0, t1, a1, b1)
        x2, v2, c2 = minimum_jerk(t, t0, t1, a2, b2)
        out[0], out[1], out[2], out[3], out[4], out[5] = x1, x2, v1, v2, c1, c2


# ---------------------------------------------------------------- plant


@_jit
def model_terms(m: FloatArray, i: int, q1: float, q2: float, v1: float, v2: float
                ) -> tuple[float, float, float, float, float]:
    """ScaledModel.terms with the coefficients a, b, d, g1, g2 at ``m[i:i + 5]``."""
    a, b, d, g1, g2 = m[i], m[i + 1], m[i + 2], m[i + 3], m[i + 4]
    c2 = math.cos(q2)
    h = b * math.sin(q2)
    m12 = d + b * c2
    g12 = g2 * math.cos(q1 + q2)
    n1 = -h * (2.0 * v1 + v2) * v2 + g1 * math.cos(q1) + g12
    n2 = h * v1 * v1 + g12
    return a + 2.0 * b * c2, m12, d, n1, n2


@_jit
def acceleration(fp: FloatArray, q1: float, q2: float, v1: float, v2: float, f1: float, f2: float
                 ) -> tuple[float, float]:
    """ArmPlant._acceleration: q'' = M^-1 (f - C q' - G - friction)."""
    m11, m12, m22, n1, n2 = model_terms(fp, F_PLANT_MODEL, q1, q2, v1, v2)
    b, qc = fp[F_VISCOUS], fp[F_COULOMB]
    r1 = f1 - n1 - (b * v1 + qc if v1 > 0.0 else b * v1 - qc if v1 < 0.0 else 0.0)
    r2 = f2 - n2 - (b * v2 + qc if v2 > 0.0 else b * v2 - qc if v2 < 0.0 else 0.0)
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det


@_jit
def payload(kind: int, fp: FloatArray, t: float) -> tuple[float, float]:
    """Up(t): arm_sim.payload's NoPayload, SinusoidalPayload or SwitchedPayload."""
    if kind == PAYLOAD_SINUSOIDAL:
        s = math.sin(fp[F_PAYLOAD_FREQUENCY] * t)
        return fp[F_PAYLOAD_A] * s, fp[F_PAYLOAD_A + 1] * s
    if kind == PAYLOAD_SWITCHED and fp[F_GRASP] <= t < fp[F_RELEASE]:
        return fp[F_SWITCHED_TORQUE], fp[F_SWITCHED_TORQUE + 1]
    return 0.0, 0.0


@_jit
def play(command: float, half_width: float, previous: float) -> float:
    """Backlash: ``max(U - b/2, min(U + b/2, V_prev))`` with Python's min/max choices."""
    hi = command + half_width
    inner = previous if previous < hi else hi
    lo = command - half_width
    return inner if inner > lo else lo


@_jit
def plant_step(ip: IntArray, fp: FloatArray, k: int, x: FloatArray, tau1: float, tau2: float) -> bool:
    """ArmPlant.step after backlash and noise: RK4 over [t_k, t_k+1]; False when non-finite."""
    h = fp[F_DT]
    hh = 0.5 * h
    t = k * h
    kind = ip[I_PAYLOAD]
    p00, p01 = payload(kind, fp, t)
    pm0, pm1 = payload(kind, fp, t + hh)
    p10, p11 = payload(kind, fp, t + h)
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    a1, a2 = acceleration(fp, q1, q2, w1, w2, tau1 - p00, tau2 - p01)
    x2q1, x2q2, x2w1, x2w2 = q1 + hh * w1, q2 + hh * w2, w1 + hh * a1, w2 + hh * a2
    b1, b2 = acceleration(fp, x2q1, x2q2, x2w1, x2w2, tau1 - pm0, tau2 - pm1)
    x3q1, x3q2, x3w1, x3w2 = q1 + hh * x2w1, q2 + hh * x2w2, w1 + hh * b1, w2 + hh * b2
    c1, c2 = acceleration(fp, x3q1, x3q2, x3w1, x3w2, tau1 - pm0, tau2 - pm1)
    x4q1, x4q2, x4w1, x4w2 = q1 + h * x3w1, q2 + h * x3w2, w1 + h * c1, w2 + h * c2
    e1, e2 = acceleration(fp, x4q1, x4q2, x4w1, x4w2, tau1 - p10, tau2 - p11)
    s = h / 6.0
    n0 = q1 + s * (w1 + 2.0 * x2w1 + 2.0 * x3w1 + x4w1)
    n1 = q2 + s * (w2 + 2.0 * x2w2 + 2.0 * x3w2 + x4w2)
    n2 = w1 + s * (a1 + 2.0 * b1 + 2.0 * c1 + e1)
    n3 = w2 + s * (a2 + 2.0 * b2 + 2.0 * c2 + e2)
    if not (math.isfinite(n0) and math.isfinite(n1) and math.isfinite(n2) and math.isfinite(n3)):
        return False
    x[0], x[1], x[2], x[3] = n0, n1, n2, n3
    return True


# ---------------------------------------------------------------- laws


@_jit
def _split(x: float) -> tuple[float, float]:
    t = x * 134217729.0  # Veltkamp: 2^27 + 1
    hi = t - (t - x)
    return hi, x - hi


@_jit
def _square(x: float) -> tuple[float, float]:
    """x * x exactly as hi + lo (Dekker's mul12)."""
    xh, xl = _split(x)
    p = xh * xh
    q = xh * xl + xl * xh
    z = p + q
    return z, p - z + q + xl * xl


@_jit
def _product(x: float, y: float) -> tuple[float, float]:
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@_jit
def weight_norm(weights: FloatArray, nodes: int) -> float:
    """``math.hypot`` of the weights row-major, computed as CPython 3.11 does (``vector_norm``:
    scaling by a power of two, exact squares, compensated sums, one correction step)."""
    top = 0.0
    nan = False
    for j in range(nodes):
        for i in range(2):
            x = abs(weights[j, i])
            nan = nan or math.isnan(x)
            if x > top:  # noqa: PLR1730 - CPython's comparison (max() differs on NaN)
                top = x
    if math.isinf(top):
        return top
    if nan:
        return math.nan
    if top == 0.0 or 2 * nodes <= 1:
        return top
    pre = 1.0
    _, exponent = math.frexp(top)
    if exponent < -1023:  # subnormal maximum: CPython divides everything by DBL_MIN first
        pre = 2.2250738585072014e-308
        top /= pre
        _, exponent = math.frexp(top)
    scale = math.ldexp(1.0, -exponent)
    total, frac1, frac2 = 1.0, 0.0, 0.0
    for j in range(nodes):
        for i in range(2):
            x = abs(weights[j, i]) / pre * scale
            hi, lo = _square(x)
            s = total + hi
            frac2 += hi - (s - total)
            total = s
            frac1 += lo
    h = math.sqrt(total - 1.0 + (frac1 + frac2))
    hi, lo = _product(-h, h)
    s = total + hi
    frac2 += hi - (s - total)
    total = s
    frac1 += lo
    h += (total - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return pre * (h / scale)


@_jit
def switch(saturate: int, inv_layer: float, s: float) -> float:
    """SlidingModeController._switch: sign, or sat(s / boundary_layer) with Python's min/max."""
    if saturate:
        x = s * inv_layer
        inner = x if x < 1.0 else 1.0
        return inner if inner > -1.0 else -1.0
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


@_jit
def run_one(ip: IntArray, fp: FloatArray, nn: FloatArray, noise: FloatArray, steps: int,
            pos_err: FloatArray, vel_err: FloatArray, effort_out: FloatArray, wnorm: FloatArray,
            record: FloatArray) -> int:
    """One run of ``steps`` samples; returns -1, or the step whose integration became non-finite.

    Writes per sample q - qd, LPF(v) - qd' (the metrics' filter), the command U and the NN
    weight norm; ``record`` (``steps`` x RECORD_WIDTH, or 0 rows) takes every signal.
    """
    law = ip[I_LAW]
    trajectory = ip[I_TRAJECTORY]
    dt_ns = ip[I_DT_NS]
    guess_reference = ip[I_REFERENCE_GUESS]
    full = record.shape[0] > 0
    ref = np.empty(6)
    x = np.empty(4)
    for i in range(4):
        x[i] = fp[F_INITIAL + i]
    applied1 = applied2 = 0.0
    # Differentiator (BackwardDifference)
    count = 0
    prev_stamp = 0
    pq1 = pq2 = 0.0
    pv1 = pv2 = 0.0
    # PID
    integral1 = integral2 = 0.0
    # Sliding mode
    c11, c12 = fp[F_C1], fp[F_C1 + 1]
    c21, c22 = fp[F_C2], fp[F_C2 + 1]
    alpha, ratio = fp[F_ALPHA], fp[F_RATIO]
    gain1, gain2 = fp[F_GAIN], fp[F_GAIN + 1]
    varpi1, varpi2 = fp[F_VARPI], fp[F_VARPI + 1]
    saturate, inv_layer = ip[I_SATURATION], fp[F_INV_LAYER]
    use_tde = ip[I_TDE]
    delay = ip[I_TDE_DELAY]
    central = ip[I_TDE_CENTRAL]
    measured = np.zeros((delay + 1, 2))  # a_j at row j % (L + 1)
    known = np.zeros(delay + 1, dtype=np.int64)
    model = np.zeros((delay, 2))  # g_j at row j % L
    use_nn = ip[I_NN]
    state_inputs = ip[I_NN_STATE]
    nodes = ip[I_NN_NODES]
    weights = np.zeros((max(nodes, 1), 2))
    mu = np.zeros(max(nodes, 1))
    lam, phi = fp[F_NN_LEARNING_RATE], fp[F_NN_LEAKAGE]
    # The score's low-pass filter (metrics.lowpass), y_0 = x_0.
    gain, keep = fp[F_FILTER_GAIN], fp[F_FILTER_KEEP]
    y1 = y2 = 0.0
    noise_row = ip[I_NOISE]

    for k in range(steps):
        stamp = k * dt_ns
        reference(trajectory, stamp * 1e-9, fp, ref)
        qd1, qd2, qdv1, qdv2, qda1, qda2 = ref[0], ref[1], ref[2], ref[3], ref[4], ref[5]
        q1, q2 = x[0], x[1]
        # BackwardDifference.update
        a_known = False
        a1 = a2 = 0.0
        if count == 0:
            dt = 0.0
            if guess_reference:
                v1, v2 = qdv1, qdv2
            else:
                v1, v2 = 0.0, 0.0
        else:
            dt = (stamp - prev_stamp) * 1e-9
            inv = 1.0 / dt
            v1, v2 = (q1 - pq1) * inv, (q2 - pq2) * inv
            if count >= 2:
                a_known = True
                a1, a2 = (v1 - pv1) * inv, (v2 - pv2) * inv
        count += 1  # noqa: SIM113 - BackwardDifference's sample count, as in the law
        prev_stamp = stamp
        pq1, pq2 = q1, q2
        pv1, pv2 = v1, v2

        e1, e2 = q1 - qd1, q2 - qd2
        ed1, ed2 = v1 - qdv1, v2 - qdv2
        t0 = t1 = t2 = t3 = t4 = t5 = t6 = t7 = t8 = t9 = t10 = t11 = t12 = t13 = 0.0
        norm = 0.0
        if law == LAW_PID:
            integral1 = integral1 + e1 * dt
            integral2 = integral2 + e2 * dt
            u1 = -(fp[F_KP] * e1 + fp[F_KI] * integral1 + fp[F_KD] * ed1)
            u2 = -(fp[F_KP + 1] * e2 + fp[F_KI + 1] * integral2 + fp[F_KD + 1] * ed2)
            t2, t3 = u1, u2
        else:
            s1, tt1, o21 = surface_terms(e1, ed1, c11, c21, alpha, ratio)
            s2, tt2, o22 = surface_terms(e2, ed2, c12, c22, alpha, ratio)
            m11, m12, m22, n1, n2 = model_terms(fp, F_LAW_MODEL, q1, q2, v1, v2)
            f1, f2 = solve2(m11, m12, m22, -n1, -n2)  # F = -M0^-1 (C0 q' + G0)
            eq1 = qda1 - f1 - tt1 - varpi1 * s1
            eq2 = qda2 - f2 - tt2 - varpi2 * s2
            nn1 = nn2 = 0.0
            if use_nn:
                if state_inputs:
                    i1, i2, i3, i4 = q1, q2, v1, v2
                else:
                    i1, i2, i3, i4 = e1, e2, ed1, ed2
                sx = sxx = 0.0
                sx += i1
                sxx += i1 * i1
                sx += i2
                sxx += i2 * i2
                sx += i3
                sxx += i3 * i3
                sx += i4
                sxx += i4 * i4
                base = nn[nodes, 0] * sxx  # the network's scale -0.5 / b^2 sits after the nodes
                for j in range(nodes):
                    mu[j] = math.exp(base + nn[j, 0] * sx + nn[j, 1])
                for j in range(nodes):
                    nn1 += weights[j, 0] * mu[j]
                    nn2 += weights[j, 1] * mu[j]
            d1 = d2 = 0.0
            if use_tde:
                # TimeDelayEstimator.estimate (delay in samples): push a_k, then a_{k-L(+1)} - g_{k-L}.
                row = k % (delay + 1)
                known[row] = 1 if a_known else 0
                measured[row, 0], measured[row, 1] = a1, a2
                if k >= delay:
                    j = k - delay + (1 if central else 0)
                    if known[j % (delay + 1)]:
                        g = (k - delay) % delay
                        d1 = measured[j % (delay + 1), 0] - model[g, 0]
                        d2 = measured[j % (delay + 1), 1] - model[g, 1]
            r1 = -gain1 * switch(saturate, inv_layer, s1)
            r2 = -gain2 * switch(saturate, inv_layer, s2)
            w1 = eq1 - nn1 - d1 + r1
            w2 = eq2 - nn2 - d2 + r2
            u1, u2 = m11 * w1 + m12 * w2, m12 * w1 + m22 * w2
            if use_tde:
                model[k % delay, 0] = w1 + f1 + nn1
                model[k % delay, 1] = w2 + f2 + nn2
            if use_nn:
                g1, g2 = lam * (o21 * s1), lam * (o22 * s2)
                kept = 1.0 - dt * phi
                for j in range(nodes):
                    weights[j, 0] = kept * weights[j, 0] + dt * g1 * mu[j]
                    weights[j, 1] = kept * weights[j, 1] + dt * g2 * mu[j]
                norm = weight_norm(weights, nodes)
            t0, t1 = s1, s2
            t2, t3 = m11 * eq1 + m12 * eq2, m12 * eq1 + m22 * eq2
            t4, t5 = -(m11 * nn1 + m12 * nn2), -(m12 * nn1 + m22 * nn2)
            t6, t7 = -(m11 * d1 + m12 * d2), -(m12 * d1 + m22 * d2)
            t8, t9 = m11 * r1 + m12 * r2, m12 * r1 + m22 * r2
            t10, t11, t12, t13 = d1, d2, nn1, nn2

        # Outputs of sample k: the score's errors, the command, the weight norm, the record.
        if k == 0:
            y1, y2 = v1, v2
        else:
            y1 = keep * y1 + gain * v1
            y2 = keep * y2 + gain * v2
        pos_err[k, 0], pos_err[k, 1] = e1, e2
        vel_err[k, 0], vel_err[k, 1] = y1 - qdv1, y2 - qdv2
        effort_out[k, 0], effort_out[k, 1] = u1, u2
        wnorm[k] = norm
        if full:
            rec = record[k]
            rec[0], rec[1], rec[2], rec[3] = q1, q2, x[2], x[3]
            rec[4], rec[5], rec[6], rec[7], rec[8], rec[9] = v1, v2, qd1, qd2, qdv1, qdv2
            rec[10], rec[11], rec[12], rec[13] = qda1, qda2, u1, u2
            rec[14], rec[15] = applied1, applied2
            rec[16], rec[17], rec[18], rec[19], rec[20], rec[21], rec[22] = t0, t1, t2, t3, t4, t5, t6
            rec[23], rec[24], rec[25], rec[26], rec[27], rec[28], rec[29] = t7, t8, t9, t10, t11, t12, t13

        # ArmPlant.step: backlash, noise held over the step, RK4.
        half = fp[F_HALF_WIDTH]
        applied1 = play(u1, half, applied1)
        applied2 = play(u2, half, applied2)
        tau1 = applied1 - noise[noise_row, k, 0]
        tau2 = applied2 - noise[noise_row, k, 1]
        if not plant_step(ip, fp, k, x, tau1, tau2):
            return k
    return -1


@numba.njit(cache=True, parallel=True)  # type: ignore[misc,untyped-decorator]
def _simulate(ip: IntArray, fp: FloatArray, nn: FloatArray, noise: FloatArray, steps: int,
              pos_err: FloatArray, vel_err: FloatArray, effort: FloatArray, wnorm: FloatArray,
              record: FloatArray, failed: IntArray) -> None:
    for r in numba.prange(ip.shape[0]):
        failed[r] = run_one(ip[r], fp[r], nn[r], noise, steps, pos_err[r], vel_err[r], effort[r], wnorm[r],
                            record[r])


def simulate(ip: IntArray, fp: FloatArray, nn: FloatArray, noise: FloatArray, steps: int,
             pos_err: FloatArray, vel_err: FloatArray, effort: FloatArray, wnorm: FloatArray,
             record: FloatArray, failed: IntArray) -> None:
    """Every run (a row of ``ip``/``fp``/``nn``) in one parallel loop, one run per thread at a time.

    ``noise`` is (sources, steps, 2), row ``ip[r, I_NOISE]`` for run r; the outputs are
    (runs, steps, ...), ``record`` (runs, steps or 0, RECORD_WIDTH); ``failed[r]`` is -1
    or the step where run r's state became non-finite.
    """
    with numba.parallel_chunksize(1):  # runs differ in cost: hand them out one at a time
        _simulate(ip, fp, nn, noise, steps, pos_err, vel_err, effort, wnorm, record, failed)
