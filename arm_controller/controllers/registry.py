"""The installed control laws: the entry-point group ``arm_controller.controllers``.

Each entry point names a :class:`~arm_controller.controllers.base.ControllerPlugin`; its
name is the controller type. The paper's four laws are registered this way in the
package's own ``setup.py``, exactly as a third-party law is in its ``pyproject.toml``::

    [project.entry-points."arm_controller.controllers"]
    computed_torque = "computed_torque:PLUGIN"

Listings are ordered by the plugins' ``rank`` (the paper's laws first, in the paper's
order), then by name. Discovery runs once per process (:func:`refresh` runs it again).
"""

from __future__ import annotations

import functools
from importlib.metadata import entry_points
from pathlib import Path

from arm_controller.controllers.base import Controller, ControllerPlugin
from arm_controller.controllers.config import ControllerConfig
from arm_sim.params import ConfigError

GROUP = "arm_controller.controllers"


class PluginError(ConfigError):
    """An entry point of the group that does not load or does not keep the contract."""


@functools.cache
def _plugins() -> dict[str, ControllerPlugin]:
    found: list[ControllerPlugin] = []
    for ep in entry_points(group=GROUP):
        try:
            plugin = ep.load()
        except Exception as exc:  # a broken third-party plugin: name it, do not crash on import
            raise PluginError("controller_type", f"plugin {ep.name!r} ({ep.value}) does not load: "
                              f"{exc.__class__.__name__}: {exc}") from None
        if not isinstance(plugin, ControllerPlugin) or plugin.name != ep.name:
            raise PluginError("controller_type", f"entry point {ep.name!r} ({ep.value}) is not a ControllerPlugin "
                              f"named {ep.name!r}")
        if not issubclass(plugin.config_class, ControllerConfig):
            raise PluginError("controller_type", f"plugin {ep.name!r}: config_class does not extend ControllerConfig")
        found.append(plugin)
    found.sort(key=lambda p: (p.rank, p.name))
    return {p.name: p for p in found}


def refresh() -> None:
    """Discover the installed plugins again (after installing one in this process)."""
    _plugins.cache_clear()


def controller_types() -> tuple[str, ...]:
    """Names of every installed law, in listing order."""
    return tuple(_plugins())


def get(name: str, key: str = "controller_type") -> ControllerPlugin:
    """The plugin named ``name``; a :class:`ConfigError` on ``key`` lists the installed ones."""
    plugins = _plugins()
    plugin = plugins.get(name)
    if plugin is None:
        raise ConfigError(key, f"got {name!r}; expected one of {', '.join(plugins)} (installed control laws)")
    return plugin


def config_class(name: str) -> type[ControllerConfig]:
    """The config dataclass of the law ``name``."""
    return get(name).config_class


def label(name: str) -> str:
    """The law's name in tables and legends (its type if it is not installed)."""
    plugin = _plugins().get(name)
    return plugin.title if plugin is not None else name


def rank(name: str) -> int:
    """Position of ``name`` in :func:`controller_types` (after all of them if unknown)."""
    names = controller_types()
    return names.index(name) if name in names else len(names)


def parameter_file(directory: Path, name: str) -> Path:
    """``directory/<name>.yaml`` if it exists, else the plugin's own defaults (if it has some)."""
    path = directory / f"{name}.yaml"
    if path.exists():
        return path
    plugin = get(name)
    return Path(plugin.defaults) if plugin.defaults else path


def make_controller(config: ControllerConfig) -> Controller:
    """The law of ``config.controller_type``, built by its plugin from ``config``."""
    plugin = get(config.controller_type)
    if not isinstance(config, plugin.config_class):
        raise TypeError(f"{type(config).__name__} is not a config of {plugin.name!r} "
                        f"(expected {plugin.config_class.__name__})")
    return plugin.factory(config)
