"""arm_controller.signals: signals as Interrupted, and a block they cannot cut in two."""

from __future__ import annotations

import os
import signal

import pytest

from arm_controller.signals import Interrupted, signals_deferred, signals_raise


def test_a_signal_raises_interrupted_with_the_shell_exit_code() -> None:
    with pytest.raises(Interrupted) as caught, signals_raise():
        os.kill(os.getpid(), signal.SIGHUP)
        for _ in range(1000):
            pass
    assert caught.value.exit_code == 128 + signal.SIGHUP


def test_a_deferred_signal_lands_after_the_block() -> None:
    done = []
    with pytest.raises(Interrupted), signals_raise():
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGHUP)
            for _ in range(10_000):  # time for a handler to run, were the signal not blocked
                pass
            done.append("block finished")
        done.append("after the block")  # not reached: the signal lands as the block ends
    assert done == ["block finished"]
    assert signal.SIGHUP not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # unblocked again
