"""The installed control laws: the entry-point group ``arm_controller.controllers``.

Each entry point names a :class:`~arm_controller.controllers.base.ControllerPlugin`; its
name is the controller type. The paper's four laws are registered this way in the
package's own ``setup.py``, exactly as a third-party law is in its ``pyproject.toml``::

    [project.entry-points."arm_controller.controllers"]
    computed_torque = "computed_torque:PLUGIN"

Third-party code is part of every tool that loads it, so (docs/plugins.md):

- entry points are read once per process (:func:`refresh` reads them again) and a plugin
  is imported only when its name is used (:func:`get`); a tool that uses none of a broken
  plugin's names never notices it;
- a plugin that does not load or does not keep the contract is *broken*: using it is a
  :class:`PluginError` naming its distribution and the error; listings
  (:func:`listing`) show it as ``name (broken: <distribution> <version>: <error>)`` and
  go on; :func:`controller_types` leaves it out;
- a name registered by two distributions is an error naming both, for every use of
  that name, unless ``ARM_CONTROLLER_OVERRIDE=name=distribution[,name=distribution]``
  chooses one; so a third party cannot take over a built-in name (the paper's four,
  registered by :data:`BUILTIN_DISTRIBUTION`) unless the user says so;
- a plugin's config field named like a parameter of the controller node
  (:func:`arm_controller.controllers.node_config.node_parameters`) makes it broken.

:func:`provenance` is the distribution and version of the law a name resolves to (a run's
bag records it). Listings are ordered by the plugins' ``rank`` (the paper's laws first,
in the paper's order), then by name.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

from arm_controller.controllers.base import Controller, ControllerPlugin
from arm_controller.controllers.config import ControllerConfig
from arm_controller.controllers.node_config import node_parameters
from arm_sim.params import ConfigError

GROUP = "arm_controller.controllers"
BUILTIN_DISTRIBUTION = "arm_controller"  # this package: it registers the paper's four laws
OVERRIDE_ENV = "ARM_CONTROLLER_OVERRIDE"


class PluginError(ConfigError):
    """A law that cannot be used: it does not load, breaks the contract, or its name is ambiguous."""


@dataclass(frozen=True)
class Registration:
    """One entry point of the group, not loaded: its name and the distribution that declares it."""

    name: str
    distribution: str
    version: str
    entry_point: EntryPoint

    @property
    def builtin(self) -> bool:
        """Whether this package registered it."""
        return is_builtin_distribution(self.distribution)

    @property
    def where(self) -> str:
        """``<distribution> <version>``."""
        return f"{self.distribution} {self.version}"


def _normal(name: str) -> str:
    return name.lower().replace("-", "_").replace(".", "_")


def is_builtin_distribution(distribution: str) -> bool:
    """Whether ``distribution`` (as a bag records it) is this package."""
    return _normal(distribution) == _normal(BUILTIN_DISTRIBUTION)


@functools.cache
def _registrations() -> dict[str, tuple[Registration, ...]]:
    """Every entry point of the group by name (nothing imported)."""
    found: dict[str, list[Registration]] = {}
    for ep in entry_points(group=GROUP):
        dist = ep.dist
        name = str(dist.metadata["Name"]) if dist is not None and dist.metadata["Name"] else "unknown distribution"
        version = str(dist.version) if dist is not None else "?"
        found.setdefault(ep.name, []).append(Registration(ep.name, name, version, ep))
    # This package's first, then by distribution: messages do not depend on the order of sys.path.
    return {name: tuple(sorted(regs, key=lambda r: (not r.builtin, _normal(r.distribution))))
            for name, regs in sorted(found.items())}


@functools.cache
def _overrides() -> dict[str, str]:
    """``ARM_CONTROLLER_OVERRIDE``: law name -> the distribution chosen for it."""
    text = os.environ.get(OVERRIDE_ENV, "")
    chosen: dict[str, str] = {}
    for item in (i.strip() for i in text.split(",")):
        if not item:
            continue
        name, sep, dist = (x.strip() for x in item.partition("="))
        if not sep or not name or not dist:
            raise ConfigError(OVERRIDE_ENV, f"got {item!r}; expected name=distribution[,name=distribution...]",
                              "environment")
        chosen[name] = dist
    return chosen


def _resolve(name: str, key: str) -> Registration | None:
    """The one registration ``name`` means (None: not registered); PluginError when ambiguous."""
    regs = _registrations().get(name)
    if not regs:
        return None
    wanted = _overrides().get(name)
    if wanted is not None:
        for reg in regs:
            if _normal(reg.distribution) == _normal(wanted):
                return reg
        raise PluginError(key, f"{OVERRIDE_ENV} chooses {wanted} for law {name!r}, but {wanted} does not "
                               f"register it (registered by {', '.join(r.where for r in regs)})", "environment")
    if len(regs) > 1:
        builtin = " (a built-in name)" if any(r.builtin for r in regs) else ""
        raise PluginError(key, f"law {name!r}{builtin} is registered by {len(regs)} distributions: "
                               f"{' and '.join(f'{r.where} ({r.entry_point.value})' for r in regs)}; "
                               f"choose one with {OVERRIDE_ENV}={name}=<distribution>")
    return regs[0]


def _check(plugin: object, reg: Registration) -> str | None:
    """Why the loaded object is not a usable plugin named ``reg.name`` (None: it is)."""
    if not isinstance(plugin, ControllerPlugin) or plugin.name != reg.name:
        return f"{reg.entry_point.value} is not a ControllerPlugin named {reg.name!r}"
    if not (isinstance(plugin.config_class, type) and issubclass(plugin.config_class, ControllerConfig)
            and dataclasses.is_dataclass(plugin.config_class)):
        return "its config_class is not a dataclass extending ControllerConfig"
    reserved = node_parameters()
    for f in dataclasses.fields(plugin.config_class):
        if f.name in reserved:
            return (f"config field {f.name!r} of {plugin.config_class.__name__} collides with "
                    f"{reserved[f.name]}; rename the field")
    return None


@functools.cache
def _load(reg: Registration) -> ControllerPlugin | str:
    """The plugin of ``reg``, or why it is broken (``<distribution> <version>: <error>``)."""
    try:
        plugin = reg.entry_point.load()
    except Exception as exc:  # third-party code: any error makes the plugin broken, not the tool
        message = " ".join(str(exc).split())
        return f"{reg.where}: {type(exc).__name__}" + (f": {message}" if message else "")
    problem = _check(plugin, reg)
    return f"{reg.where}: {problem}" if problem is not None else plugin  # type: ignore[return-value]


def refresh() -> None:
    """Discover the installed plugins again (after installing one in this process)."""
    _registrations.cache_clear()
    _overrides.cache_clear()
    _load.cache_clear()


def names() -> tuple[str, ...]:
    """Every registered name, sorted, whether or not it loads (nothing imported)."""
    return tuple(_registrations())


def _state(name: str) -> ControllerPlugin | str:
    """The plugin ``name`` means, or why it cannot be used (one clause)."""
    try:
        reg = _resolve(name, "controller_type")
    except PluginError as exc:
        return exc.message
    if reg is None:
        return "not installed"
    return _load(reg)


def _healthy() -> list[ControllerPlugin]:
    found = [p for p in (_state(n) for n in names()) if isinstance(p, ControllerPlugin)]
    return sorted(found, key=lambda p: (p.rank, p.name))


def controller_types() -> tuple[str, ...]:
    """Names of every installed law that loads, in listing order (imports every plugin)."""
    return tuple(p.name for p in _healthy())


def broken() -> dict[str, str]:
    """Names that cannot be used, each with why: ``broken: <dist> <version>: <error>`` or the ambiguity."""
    out = {}
    for name in names():
        state = _state(name)
        if isinstance(state, str):
            out[name] = state if state.startswith("law ") else f"broken: {state}"
    return out


def listing() -> list[str]:
    """Every registered law for a help text or a note: the usable ones, then
    ``name (broken: <distribution> <version>: <error>)``."""
    return [*controller_types(), *(f"{name} ({why})" for name, why in broken().items())]


def get(name: str, key: str = "controller_type") -> ControllerPlugin:
    """The plugin named ``name`` (only it is imported); a :class:`ConfigError` on ``key`` for a name
    not installed (listing the installed ones), a :class:`PluginError` for a broken or ambiguous one."""
    reg = _resolve(name, key)
    if reg is None:
        raise ConfigError(key, f"got {name!r}; expected one of {', '.join(listing())} (installed control laws)")
    plugin = _load(reg)
    if isinstance(plugin, str):
        raise PluginError(key, f"law {name!r} is broken: {plugin}")
    return plugin


def provenance(name: str) -> tuple[str, str]:
    """(distribution, version) of the law ``name`` resolves to (PluginError / ConfigError as :func:`get`)."""
    get(name)
    reg = _resolve(name, "controller_type")
    assert reg is not None
    return reg.distribution, reg.version


def config_class(name: str) -> type[ControllerConfig]:
    """The config dataclass of the law ``name``."""
    return get(name).config_class


def builtin_label(name: str) -> str | None:
    """The label this package gives ``name`` (one of the paper's laws), whatever else is installed."""
    for reg in _registrations().get(name, ()):
        if reg.builtin:
            plugin = _load(reg)
            return plugin.title if isinstance(plugin, ControllerPlugin) else None
    return None


def recorded_label(name: str, recorded: str = "") -> str:
    """The label of a recorded run of ``name``: the one its bag recorded, else (a bag from before
    labels were recorded) this package's own for a paper law, else the name; never the label of
    whatever third-party law is installed now."""
    return recorded or builtin_label(name) or name


def label(name: str) -> str:
    """The law's name in tables and legends (its type if it cannot be resolved)."""
    plugin = _state(name)
    return plugin.title if isinstance(plugin, ControllerPlugin) else name


UNRANKED = 1 << 30  # the rank of a name that cannot be resolved: after every law


def rank(name: str) -> int:
    """The plugin's ``rank`` (its place in listings, ties by name; :data:`UNRANKED` when it cannot
    be used); imports only that plugin."""
    plugin = _state(name)
    return plugin.rank if isinstance(plugin, ControllerPlugin) else UNRANKED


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
