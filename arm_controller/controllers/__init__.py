"""Control laws as plugins: the contract (:mod:`.base`, :mod:`.base_config`), the registry
(:mod:`.registry`) and the paper's four laws, one package per law as a plugin writes it
(:mod:`.pid`, :mod:`.nftsmc`: config, kernel, wrapper), registered like any plugin."""

from __future__ import annotations

from arm_controller.controllers.base import Controller, ControllerBase, ControllerPlugin, ControlOutput
from arm_controller.controllers.registry import PluginError, controller_types, make_controller

__all__ = [
    "ControlOutput", "Controller", "ControllerBase", "ControllerPlugin", "PluginError", "controller_types",
    "make_controller",
]
