"""arm_sim.jit: preload loads a compiled function's machine code for given argument types and runs nothing;
borrowed views write through to their owners, whole tuples of them too, and own no reference."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from numba.core import cgutils, types
from numba.extending import intrinsic

from arm_controller.controllers import registry
from arm_controller.engines.experiment import load_controller
from arm_controller.paths import config_dir
from arm_sim.jit import borrowed, jit, preload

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


@intrinsic  # type: ignore[misc]
def _has_owner(typingctx, array):  # type: ignore[no-untyped-def]
    """Whether ``array``'s meminfo (its owner's reference count) is set."""
    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        meminfo = context.make_array(array)(context, builder, value=args[0]).meminfo
        return builder.icmp_unsigned("!=", meminfo, cgutils.get_null_value(meminfo.type))
    return types.boolean(array), codegen


@jit
def _fill_borrowed(x: np.ndarray, state: tuple[np.ndarray, tuple[np.ndarray, float]]) -> tuple[bool, bool, float]:
    owned = _has_owner(x)
    x = borrowed(x)
    a, (b, scale) = borrowed(state)
    for j in range(x.shape[0]):
        x[j] = scale * j
        a[j] = x[j] + 1.0
        b[j, j] = a[j] + 1.0
    view = a[1:]
    return owned, _has_owner(x) or _has_owner(a) or _has_owner(b) or _has_owner(view), scale


def test_borrowed_views_write_through_and_own_nothing() -> None:
    if numba.config.DISABLE_JIT:
        pytest.skip("NUMBA_DISABLE_JIT=1: borrowed is the identity (test_borrowed_is_the_identity_in_python)")
    x, a, b = np.zeros(3), np.zeros(3), np.zeros((3, 3))
    owned, borrowed_owned, scale = _fill_borrowed(x, (a, (b, 2.0)))
    assert owned and not borrowed_owned  # a plain argument has an owner; a borrowed view, or a view of one, not
    assert scale == 2.0
    assert x.tolist() == [0.0, 2.0, 4.0] and a.tolist() == [1.0, 3.0, 5.0]
    assert np.diag(b).tolist() == [2.0, 4.0, 6.0] and b.sum() == 12.0


def test_borrowed_is_the_identity_in_python() -> None:
    state = (np.zeros(2), (np.ones(2), 3.0))
    assert borrowed.__name__ == "_identity" if numba.config.DISABLE_JIT else borrowed.__name__ == "_borrowed"
    if numba.config.DISABLE_JIT:
        assert borrowed(state) is state
