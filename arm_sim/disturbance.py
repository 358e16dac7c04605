"""External disturbance d(t): bounded white noise (paper Section 4.1, d1 = d2 = 0.01).

I.i.d. uniform samples in [-bound, bound] per joint, one fresh vector each integration
step, from a seeded PCG64 generator: the same sequence for every controller at the same
seed. Samples are drawn in blocks for speed; the sequence does not depend on the block
size (each double consumes one generator output, in order). The block is small (256
steps, about 0.05 ms to draw and convert) because a realtime plant draws it inside one
tick: a block of 8192 took 4-5 ms, every 0.82 s, and made the commands of that tick late
(bench/realtime.py).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


class UniformDisturbance:
    """``next()`` returns the disturbance torque per joint for the next step [N m] (one joint per bound)."""

    def __init__(self, bound: tuple[float, ...], seed: int, block: int = 256) -> None:
        if any(not b >= 0.0 for b in bound):
            raise ValueError(f"disturbance bound must be >= 0, got {bound!r}")
        self.bound = bound
        self.seed = seed
        self.block = block
        self.reset()

    def reset(self) -> None:
        """Restart the sequence from ``seed`` (the same samples again)."""
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self._buffer: list[tuple[float, ...]] = []
        self._index = 0

    def draw(self, n: int) -> npt.NDArray[np.float64]:
        """The next ``n`` samples as an (n, joints) array (the batch engine takes a whole run at once)."""
        samples: npt.NDArray[np.float64] = (self._rng.uniform(-1.0, 1.0, size=(n, len(self.bound)))
                                            * np.asarray(self.bound))
        return samples

    def next(self) -> tuple[float, ...]:
        """The next sample d per joint, uniform in [-bound, bound] (drawn ``block`` at a time)."""
        if self._index >= len(self._buffer):
            self._buffer = [tuple(row) for row in self.draw(self.block).tolist()]
            self._index = 0
        sample = self._buffer[self._index]
        self._index += 1
        return sample
