"""ROS parameters from the same specs as the YAML loader (arm_sim.params).

``declare(node, cls, defaults)`` declares one ROS parameter per config field, with a
descriptor carrying the description and range; ``read(node, cls)`` builds the validated
config object. At run time ``validate_on_set(node, cls, apply)`` refuses, in the on-set
callback, a value the config would refuse (``SetParametersResult(successful=False,
reason=...)``: nothing changes) and applies an accepted one in the post-set callback,
naming the fields that changed, so a node rebuilds only what depends on them;
``refuse_changes(node, why)`` is for a node whose parameters are fixed once it runs.

Overrides (``-p``, ``--params-file``, ``parameter_overrides``) meet the same rules as the
YAML loader: a float parameter takes an integer or a string that spells a float (rcl's
parser reads ``1e6`` as a double but ``2`` as an integer and ``"2.5"``/``1_000.0`` as
strings). ``refuse_undeclared(node)``, called by ``read`` (nodes declare everything before they
read) and again by the spin loop, refuses an override the node did not declare (a typo
would otherwise run the default).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter

from arm_controller.nodes.controller_config import ROS_BUILTIN_PARAMETERS, ROS_BUILTIN_PREFIXES
from arm_sim import params

T = TypeVar("T")


def _descriptor(p: params.Parameter, read_only: bool) -> ParameterDescriptor:
    spec = p.spec
    d = ParameterDescriptor(description=f"{spec.description}; {spec.allowed(p.kind)}", read_only=read_only)
    if not p.is_array and spec.minimum is not None and spec.maximum is not None:
        if p.kind is float and math.isfinite(spec.minimum) and math.isfinite(spec.maximum):
            d.floating_point_range = [FloatingPointRange(from_value=spec.minimum, to_value=spec.maximum, step=0.0)]
        elif p.kind is int:
            d.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    return d


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _python_value(value: Any) -> Any:
    if isinstance(value, list | tuple) or type(value).__name__ == "array":
        return tuple(value)
    return value


# Declared by rclpy itself (Node, TypeDescriptionService, QoS overriding options).
BUILTIN_PARAMETERS = ROS_BUILTIN_PARAMETERS
BUILTIN_PREFIXES = ROS_BUILTIN_PREFIXES


def _as_float(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return float(value)
    return params.as_float(value) if isinstance(value, str) else None


def _coerce_override(node: Node, p: params.Parameter) -> None:
    """Turn an override of a float parameter given as an int or a float's text into a double."""
    overrides: dict[str, RosParameter[Any]] = node._parameter_overrides  # rclpy keeps the overrides here
    given = overrides.get(p.name)
    if given is None or p.kind is not float:
        return
    value = given.value
    coerced: Any = None
    if p.is_array and (isinstance(value, list | tuple) or type(value).__name__ == "array"):
        items = [_as_float(v) for v in value]
        if items and all(x is not None for x in items) and any(not isinstance(v, float) for v in value):
            coerced = items
    elif not p.is_array and not isinstance(value, float):
        coerced = _as_float(value)
    if coerced is not None:
        overrides[p.name] = RosParameter(p.name, value=coerced)


def refuse_undeclared(node: Node) -> None:
    """ConfigError naming the first override ``node`` did not declare, and the closest valid name."""
    overrides: dict[str, RosParameter[Any]] = node._parameter_overrides
    declared = {name for name in node._parameters}
    unknown = sorted(
        name for name in overrides
        if name not in declared and name not in BUILTIN_PARAMETERS and not name.startswith(BUILTIN_PREFIXES)
    )
    if unknown:
        known = sorted(declared - BUILTIN_PARAMETERS)
        raise params.ConfigError(
            unknown[0], params.unknown_message(unknown[0], known, f"not a parameter of node '{node.get_name()}'"),
            f"node '{node.get_name()}'",
        )


def declare(node: Node, cls: type[Any], defaults: Mapping[str, Any] | None = None,
            read_only: frozenset[str] = frozenset()) -> None:
    """Declare every parameter of config class ``cls`` on ``node``."""
    defaults = defaults or {}
    for p in params.schema(cls):
        if node.has_parameter(p.name):
            continue
        _coerce_override(node, p)
        default = defaults.get(p.name, p.default)
        node.declare_parameter(p.name, _ros_value(default), _descriptor(p, p.name in read_only))


def values(node: Node, cls: type[Any]) -> dict[str, Any]:
    """The current values of ``cls``'s parameters on ``node``, arrays as tuples (unvalidated)."""
    return {p.name: _python_value(node.get_parameter(p.name).value) for p in params.schema(cls)}


def read(node: Node, cls: type[T]) -> T:
    """The validated config of ``cls`` from ``node``'s parameters (ConfigError if invalid).

    A node declares all its parameters before it reads any, so an override still
    undeclared here is a mistake: refused (:func:`refuse_undeclared`) before the node
    does anything with its configuration.
    """
    refuse_undeclared(node)
    return params.parse(cls, values(node, cls), f"node '{node.get_name()}'")


def changed_names(before: Any, after: Any, cls: type[Any]) -> frozenset[str]:
    """Names of the fields of ``cls`` whose value differs between configs ``before`` and ``after``."""
    return frozenset(p.name for p in params.schema(cls) if getattr(before, p.name) != getattr(after, p.name))


def validate_on_set(node: Node, cls: type[T], apply: Callable[[T, frozenset[str]], None] | None = None) -> None:
    """Refuse a set that makes ``cls``'s config invalid; after an accepted one, ``apply`` what changed.

    Two rclpy callbacks: the on-set callback only validates (a refused set changes
    nothing: no parameter, no state of the node); the post-set callback, run once the
    values are stored, calls ``apply(config, changed)`` with the new config and the
    names of the fields whose value changed, and only when there is one (setting a
    parameter to its current value, or one that is not ``cls``'s such as
    ``use_sim_time``, applies nothing).
    """
    names = {p.name for p in params.schema(cls)}
    source = f"node '{node.get_name()}'"
    applied: list[T] = [params.parse(cls, values(node, cls), source)]

    def on_set(changes: list[RosParameter[Any]]) -> SetParametersResult:
        mine = [change for change in changes if change.name in names]
        if not mine:
            return SetParametersResult(successful=True)
        current = values(node, cls)
        for change in mine:
            current[change.name] = _python_value(change.value)
        try:
            params.parse(cls, current, source)
        except params.ConfigError as exc:
            node.get_logger().warning(f"refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def post_set(changes: list[RosParameter[Any]]) -> None:
        if not any(change.name in names for change in changes):
            return
        config = params.parse(cls, values(node, cls), source)
        changed = changed_names(applied[0], config, cls)
        applied[0] = config
        if changed and apply is not None:
            apply(config, changed)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)


def refuse_changes(node: Node, why: str) -> None:
    """Refuse every parameter set on ``node`` at run time (its parameters are read once, at start-up)."""

    def on_set(changes: list[RosParameter[Any]]) -> SetParametersResult:
        names = ", ".join(change.name for change in changes)
        return SetParametersResult(successful=False, reason=f"{why} ({names})")

    node.add_on_set_parameters_callback(on_set)
