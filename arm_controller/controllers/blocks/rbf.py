"""Adaptive radial basis function network, paper Eqs. 17-20, 35-37 and 52.

Hidden layer of Gaussians  mu_j(x) = exp(-||x - c_j||^2 / (2 b^2))   (Eq. 18)
Output                     N_hat = W_hat^T mu                        (Eq. 35)
Adaptive law               W_hat' = Lambda mu (O2 s)^T - phi W_hat     (Eq. 52)

integrated with explicit Euler once per control step. Lambda = lambda I and phi = phi I
(the paper: Lambda = I, phi = I). The paper gives neither inputs, centres, widths nor
the node count; they are configuration (see docs/modelling.md). Plain floats: a few nodes and two
outputs are far cheaper without numpy per step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


class RadialBasisNetwork:
    """k Gaussian nodes over an m-dimensional input, two outputs (one per joint)."""

    def __init__(
        self,
        centres: Sequence[Sequence[float]],
        width: float,
        learning_rate: float = 1.0,
        leakage: float = 1.0,
    ) -> None:
        if not centres or len({len(c) for c in centres}) != 1:
            raise ValueError("centres must be a non-empty list of equal-length vectors")
        if not width > 0.0:
            raise ValueError(f"width must be > 0, got {width!r}")
        self.centres = [tuple(float(x) for x in c) for c in centres]
        self.width = width
        self.learning_rate = learning_rate
        self.leakage = leakage
        self._scale = -0.5 / (width * width)
        # Centres on the diagonal (level * (1, ..., 1), the usual grid): then
        # ||x - l 1||^2 = sum x^2 - 2 l sum x + m l^2, one pass over x for all nodes.
        first = self.centres[0]
        m = len(first)
        diagonal = all(all(ci == c[0] for ci in c) for c in self.centres)
        self._diagonal = (
            [(-2.0 * c[0] * self._scale, m * c[0] * c[0] * self._scale) for c in self.centres] if diagonal else None
        )
        self.reset()

    @property
    def scale(self) -> float:
        """-1 / (2 b^2), the factor of the squared distance in Eq. 18."""
        return self._scale

    @property
    def diagonal(self) -> list[tuple[float, float]] | None:
        """Per node (a_j, c_j) with mu_j = exp(scale sum x^2 + a_j sum x + c_j), for centres
        on the diagonal (None otherwise): what :meth:`hidden` evaluates."""
        return self._diagonal

    @property
    def nodes(self) -> int:
        """k, the number of hidden nodes."""
        return len(self.centres)

    def reset(self) -> None:
        """W_hat = 0, the initial weights."""
        # W_hat(0) = 0: rows are hidden nodes, columns joints.
        self.weights = [[0.0, 0.0] for _ in self.centres]

    def hidden(self, x: Sequence[float]) -> list[float]:
        """mu(x), Eq. 18."""
        scale = self._scale
        exp = math.exp
        if self._diagonal is not None:
            sx = sxx = 0.0
            for xi in x:
                sx += xi
                sxx += xi * xi
            base = scale * sxx
            return [exp(base + a * sx + b) for a, b in self._diagonal]
        out = []
        for c in self.centres:
            d2 = 0.0
            for xi, ci in zip(x, c, strict=True):
                d2 += (xi - ci) * (xi - ci)
            out.append(math.exp(scale * d2))
        return out

    def output(self, mu: Sequence[float]) -> tuple[float, float]:
        """N_hat = W_hat^T mu, Eq. 35."""
        n1 = n2 = 0.0
        for m, (w1, w2) in zip(mu, self.weights):  # noqa: B905 - equal lengths by construction
            n1 += w1 * m
            n2 += w2 * m
        return n1, n2

    def adapt(self, mu: Sequence[float], o2s: tuple[float, float], dt: float) -> None:
        """One Euler step of Eq. 52 with ``o2s`` = O2 . s (element-wise)."""
        lam, phi = self.learning_rate, self.leakage
        g1, g2 = lam * o2s[0], lam * o2s[1]
        keep = 1.0 - dt * phi
        for m, w in zip(mu, self.weights):  # noqa: B905 - equal lengths by construction
            w[0] = keep * w[0] + dt * g1 * m
            w[1] = keep * w[1] + dt * g2 * m

    def flat_weights(self) -> list[float]:
        """W_hat row-major (hidden x joints)."""
        return [x for row in self.weights for x in row]

    def weight_norm(self) -> float:
        """Frobenius norm of W_hat."""
        return math.hypot(*(x for row in self.weights for x in row))


def weight_norm(weights: Sequence[float]) -> float:
    """Frobenius norm of flattened weights (0 for none)."""
    return math.hypot(*weights)


def grid_centres(levels: Sequence[float], inputs: int) -> list[tuple[float, ...]]:
    """Centres c_j = levels[j] * (1, ..., 1): one node per level (the usual RBF-SMC grid)."""
    return [tuple(float(level) for _ in range(inputs)) for level in levels]
