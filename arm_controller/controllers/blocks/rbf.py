"""Adaptive radial basis function network, paper Eqs. 17-20, 35-37 and 52.

Hidden layer of Gaussians  mu_j(x) = exp(-||x - c_j||^2 / (2 b^2))   (Eq. 18)
Output                     N_hat = W_hat^T mu                        (Eq. 35)
Adaptive law               W_hat' = Lambda mu (O2 s)^T - phi W_hat     (Eq. 52)

integrated with explicit Euler once per control step. Lambda = lambda I and phi = phi I
(the paper: Lambda = I, phi = I). The paper gives neither inputs, centres, widths nor
the node count; they are configuration (see docs/modelling.md).

The math is compiled functions over arrays (:func:`hidden`, :func:`output`, :func:`adapt`,
:func:`frobenius`); :class:`RadialBasisNetwork` holds the weights for Python callers.
Centres on the diagonal (level * (1, ..., 1), the grid of :func:`grid_centres`) take one
pass over x for all nodes: ||x - l 1||^2 = sum x^2 - 2 l sum x + m l^2, so
mu_j = exp(scale sum x^2 + a_j sum x + c_j) with the per-node table (a_j, c_j) of
:func:`diagonal_table`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit

FloatArray = npt.NDArray[np.float64]


def diagonal_table(levels: Sequence[float] | FloatArray, inputs: int, width: float) -> FloatArray:
    """Per node ``(a_j, c_j) = (-2 l_j scale, m l_j^2 scale)`` for centres ``l_j (1, ..., 1)`` of ``m`` inputs."""
    scale = -0.5 / (width * width)
    return np.array([(-2.0 * c * scale, inputs * c * c * scale) for c in levels], dtype=float).reshape(-1, 2)


@jit
def hidden(table: FloatArray, scale: float, x: FloatArray, mu: FloatArray) -> None:
    """mu(x) of Eq. 18 into ``mu``, centres on the diagonal: ``table`` is :func:`diagonal_table`'s
    rows one after the other (flat: no view made per call), ``x`` the input in C order (a vector,
    or the law's two work rows [e or q; e' or q'] as they are)."""
    sx = 0.0
    sxx = 0.0
    for value in x.flat:
        sx += value
        sxx += value * value
    base = scale * sxx
    for j in range(mu.shape[0]):
        mu[j] = math.exp(base + table[2 * j] * sx + table[2 * j + 1])


@jit
def hidden_general(centres: FloatArray, scale: float, x: FloatArray, mu: FloatArray) -> None:
    """mu(x) of Eq. 18 into ``mu`` for any centres (rows of ``centres``)."""
    for j in range(centres.shape[0]):
        d2 = 0.0
        for i in range(x.shape[0]):
            d2 += (x[i] - centres[j, i]) * (x[i] - centres[j, i])
        mu[j] = math.exp(scale * d2)


@jit
def output(weights: FloatArray, mu: FloatArray, out: FloatArray) -> None:
    """N_hat = W_hat^T mu (Eq. 35) into ``out``; ``weights`` is nodes x joints."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    for j in range(weights.shape[0]):
        for i in range(out.shape[0]):
            out[i] += weights[j, i] * mu[j]


@jit
def adapt(weights: FloatArray, mu: FloatArray, o2s: FloatArray, learning_rate: float, leakage: float,
          dt: float) -> None:
    """One Euler step of Eq. 52 with ``o2s`` = O2 . s (element-wise): W += dt (lambda mu (O2 s)^T - phi W)."""
    n = o2s.shape[0]
    keep = 1.0 - dt * leakage
    for j in range(weights.shape[0]):
        for i in range(n):
            weights[j, i] = keep * weights[j, i] + dt * (learning_rate * o2s[i]) * mu[j]


@jit
def _split(x: float) -> tuple[float, float]:
    t = x * 134217729.0  # Veltkamp: 2^27 + 1
    hi = t - (t - x)
    return hi, x - hi


@jit
def _product(x: float, y: float) -> tuple[float, float]:
    """x * y exactly as hi + lo (Dekker's mul12)."""
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@jit
def frobenius(values: FloatArray) -> float:
    """``math.hypot(*values)`` (row-major for a matrix), computed as CPython 3.11 does
    (``vector_norm``: scaling by a power of two, exact squares, compensated sums, one
    correction step), so compiled and Python callers agree bit for bit."""
    count = values.size
    top = 0.0
    nan = False
    for value in values.flat:  # row-major for any layout, no copy (ravel copies: 11 ns even when empty)
        x = abs(value)
        nan = nan or math.isnan(x)
        if x > top:  # noqa: PLR1730 - CPython's comparison (max() differs on NaN)
            top = x
    if math.isinf(top):
        return top
    if nan:
        return math.nan
    if top == 0.0 or count <= 1:
        return top
    pre = 1.0
    _, exponent = math.frexp(top)
    if exponent < -1023:  # subnormal maximum: CPython divides everything by DBL_MIN first
        pre = 2.2250738585072014e-308
        top /= pre
        _, exponent = math.frexp(top)
    scale = math.ldexp(1.0, -exponent)
    total, frac1, frac2 = 1.0, 0.0, 0.0
    for value in values.flat:
        x = abs(value) / pre * scale
        hi, lo = _product(x, x)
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


class RadialBasisNetwork:
    """k Gaussian nodes over an m-dimensional input, one output per joint (two by default)."""

    def __init__(
        self,
        centres: Sequence[Sequence[float]],
        width: float,
        learning_rate: float = 1.0,
        leakage: float = 1.0,
        joints: int = 2,
    ) -> None:
        if not centres or len({len(c) for c in centres}) != 1:
            raise ValueError("centres must be a non-empty list of equal-length vectors")
        if not width > 0.0:
            raise ValueError(f"width must be > 0, got {width!r}")
        self.centres = np.array([[float(x) for x in c] for c in centres])
        self.width = width
        self.learning_rate = learning_rate
        self.leakage = leakage
        self.joints = joints
        self._scale = -0.5 / (width * width)
        on_diagonal = bool(np.all(self.centres == self.centres[:, :1]))
        self._table = diagonal_table(self.centres[:, 0], self.centres.shape[1], width) if on_diagonal else None
        self.reset()

    @property
    def scale(self) -> float:
        """-1 / (2 b^2), the factor of the squared distance in Eq. 18."""
        return self._scale

    @property
    def nodes(self) -> int:
        """k, the number of hidden nodes."""
        return int(self.centres.shape[0])

    @property
    def weights(self) -> FloatArray:
        """W_hat: rows are hidden nodes, columns joints."""
        return self._weights

    @weights.setter
    def weights(self, value: npt.ArrayLike) -> None:
        self._weights = np.array(value, dtype=float).reshape(self.nodes, self.joints)

    def reset(self) -> None:
        """W_hat = 0, the initial weights."""
        self._weights = np.zeros((self.nodes, self.joints))

    def hidden(self, x: Sequence[float]) -> list[float]:
        """mu(x), Eq. 18."""
        mu = np.empty(self.nodes)
        if self._table is not None:
            hidden(self._table.ravel(), self._scale, np.asarray(x, dtype=float), mu)
        else:
            hidden_general(self.centres, self._scale, np.asarray(x, dtype=float), mu)
        return mu.tolist()  # type: ignore[no-any-return]

    def output(self, mu: Sequence[float]) -> tuple[float, ...]:
        """N_hat = W_hat^T mu, Eq. 35."""
        out = np.empty(self.joints)
        output(self._weights, np.asarray(mu, dtype=float), out)
        return tuple(out.tolist())

    def adapt(self, mu: Sequence[float], o2s: Sequence[float], dt: float) -> None:
        """One Euler step of Eq. 52 with ``o2s`` = O2 . s (element-wise)."""
        adapt(self._weights, np.asarray(mu, dtype=float), np.asarray(o2s, dtype=float), self.learning_rate,
              self.leakage, dt)

    def flat_weights(self) -> list[float]:
        """W_hat row-major (hidden x joints)."""
        return self._weights.ravel().tolist()  # type: ignore[no-any-return]

    def weight_norm(self) -> float:
        """Frobenius norm of W_hat."""
        return float(frobenius(self._weights))


def weight_norm(weights: Sequence[float]) -> float:
    """Frobenius norm of flattened weights (0 for none): :func:`frobenius`, which is ``math.hypot``."""
    return float(frobenius(np.asarray(weights, dtype=float)))


def grid_centres(levels: Sequence[float], inputs: int) -> list[tuple[float, ...]]:
    """Centres c_j = levels[j] * (1, ..., 1): one node per level (the usual RBF-SMC grid)."""
    return [tuple(float(level) for _ in range(inputs)) for level in levels]
