"""Every project error is an ArmControllerError and keeps its built-in base."""

from __future__ import annotations

import pytest

from arm_controller.bags.read import BagError
from arm_controller.bags.recover import OutputError, RecoveryError
from arm_controller.controllers.registry import PluginError
from arm_controller.engines.inprocess import RunFailed
from arm_controller.engines.isolation import NoFreeDomainError
from arm_controller.errors import ArmControllerError
from arm_controller.wire.cdr import CdrError
from arm_sim.errors import ArmControllerError as SimBase
from arm_sim.params import ConfigError
from arm_sim.plant import SimulationDiverged

ERRORS = [
    (ConfigError, ValueError),
    (PluginError, ValueError),
    (CdrError, ValueError),
    (BagError, RuntimeError),
    (RunFailed, RuntimeError),
    (RecoveryError, RuntimeError),
    (OutputError, RuntimeError),
    (NoFreeDomainError, RuntimeError),
    (SimulationDiverged, RuntimeError),
]


def test_one_base_class() -> None:
    assert ArmControllerError is SimBase
    assert issubclass(ArmControllerError, Exception)


@pytest.mark.parametrize(("error", "builtin"), ERRORS, ids=[e.__name__ for e, _ in ERRORS])
def test_error_has_both_bases(error: type[Exception], builtin: type[Exception]) -> None:
    assert issubclass(error, ArmControllerError)
    assert issubclass(error, builtin)


def test_raised_errors_are_caught_by_either_base() -> None:
    with pytest.raises(ValueError, match="bad"):
        raise ConfigError("gain", "bad")
    with pytest.raises(ArmControllerError, match="bad"):
        raise ConfigError("gain", "bad")
    with pytest.raises(RuntimeError, match="gone"):
        raise BagError("gone")
    with pytest.raises(ArmControllerError, match="gone"):
        raise BagError("gone")
