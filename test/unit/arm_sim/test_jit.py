"""arm_sim.jit.preload: a compiled function's machine code is loaded for given argument types, and nothing runs."""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.controllers import registry
from arm_controller.engines.experiment import load_controller
from arm_controller.paths import config_dir
from arm_sim.jit import jit, preload

calls: list[int] = []


def _python_only(x: float) -> float:
    calls.append(1)
    return x


@jit
def _scale(x: np.ndarray, k: float) -> float:
    return float(x.sum() * k)


def test_preload_loads_the_overload_without_running() -> None:
    if not hasattr(_scale, "signatures"):
        pytest.skip("NUMBA_DISABLE_JIT=1: nothing is compiled")
    before = len(_scale.signatures)
    preload(_scale, np.zeros(3), 2.0)
    assert len(_scale.signatures) == before + 1
    preload(_scale, np.zeros(3), 2.0)  # loaded already: nothing more
    assert len(_scale.signatures) == before + 1
    assert _scale(np.ones(3), 2.0) == 6.0
    assert len(_scale.signatures) == before + 1  # the call found the preloaded overload


def test_preload_leaves_plain_python_alone() -> None:
    preload(_python_only, 1.0)
    assert calls == []


@pytest.mark.parametrize("law", ["pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn"])
def test_law_preload_changes_nothing(law: str) -> None:
    """A preloaded law's samples are those of a law that was not preloaded (preload runs no step)."""
    cfg = load_controller(config_dir(), law, {})
    a, b = registry.make_controller(cfg), registry.make_controller(cfg)
    a.preload()
    for k in range(1, 50):
        q = (0.01 * k, -0.02 * k)
        ref = ((0.1, 0.2), (0.0, 0.1), (0.0, 0.0))
        assert a.step(k * 100_000, q, ref) == b.step(k * 100_000, q, ref)
    assert a.weights() == b.weights()
