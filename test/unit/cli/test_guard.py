"""cli.common.guard: what ends a tool from outside is one line and an exit status."""

from __future__ import annotations

import signal

import pytest

from arm_controller.cli.common import guard
from arm_controller.signals import Interrupted, interrupted_cause


def _wrapped(signum: int) -> SystemError:
    # What numba's C code makes of an Interrupted raised inside its unpickling callback.
    try:
        try:
            raise Interrupted(signum)
        except Interrupted as inner:
            raise SystemError("<function _numba_unpickle> returned a result with an exception set") from inner
    except SystemError as outer:
        try:
            raise SystemError("CPUDispatcher(<function initial>) returned a result with an exception set") from outer
        except SystemError as top:
            return top


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_wrapped_by_a_c_extension_is_still_the_signal(sig: signal.Signals,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    def main() -> int:
        raise _wrapped(sig)

    assert guard("arm-study", main) == 128 + sig
    assert capsys.readouterr().err.splitlines() == [f"arm-study: interrupted by {sig.name}"]


def test_a_system_error_of_another_cause_is_not_taken_for_a_signal() -> None:
    def main() -> int:
        raise SystemError("something else") from ValueError("a bug")

    assert interrupted_cause(SystemError("x")) is None
    with pytest.raises(SystemError, match="something else"):
        guard("arm-study", main)


def test_a_cycle_of_causes_ends() -> None:
    a, b = SystemError("a"), SystemError("b")
    a.__cause__, b.__cause__ = b, a
    assert interrupted_cause(a) is None
