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

What a node was given is read through rclpy's public API only: :func:`overrides` builds a
short-lived probe node of the same name and options with
``automatically_declare_parameters_from_overrides`` and lists its parameters. A node
records its own with :func:`attach` right after rclpy's constructor (a node that does
not is probed with its name, namespace and context alone).

rcl's precedence (docs/ros-parameters.md): ``-p name:=value`` is a rule for every node
(``/**``), and rcl applies a node's sections in the order their node names first appear
in the arguments, so after ``--params-file model.yaml`` (a ``/**`` file) a later
``--params-file plant.yaml`` (a ``plant:`` section) beats ``-p duration:=2.0``.
:func:`check_command_line` compares each ``-p`` of the command line with the value the
node ended up with and refuses one that did not take, naming the fix
(``-p plant:duration:=2.0``, a rule for that node alone, always wins).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any, TypeVar

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter

from arm_controller.controllers.node_config import ROS_BUILTIN_PARAMETERS, ROS_BUILTIN_PREFIXES
from arm_sim import params, safe_yaml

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


# Node options that decide what a node is given (rclpy.node.Node's keyword arguments).
_GIVING_OPTIONS = ("context", "cli_args", "namespace", "use_global_arguments", "parameter_overrides")
_GIVEN: weakref.WeakKeyDictionary[Node, dict[str, Any]] = weakref.WeakKeyDictionary()
# The command line a context was initialised with (record_command_line), for check_command_line.
_COMMAND_LINES: weakref.WeakKeyDictionary[Context, tuple[str, ...]] = weakref.WeakKeyDictionary()


def overrides(name: str, node_options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The parameter overrides a node ``name`` built with ``node_options`` is given, ``{name: value}``.

    rcl's (``--params-file``, ``-p`` of the context's and the node's arguments) and the
    constructor's ``parameter_overrides``, as rclpy merges them, read through public API:
    a probe node (no services, no rosout) that declares every override, then is destroyed.
    """
    options = {k: v for k, v in (node_options or {}).items() if k in _GIVING_OPTIONS}
    probe = Node(name, **options, start_parameter_services=False, enable_rosout=False,
                 automatically_declare_parameters_from_overrides=True)
    try:
        given = {n: p.value for n, p in probe.get_parameters_by_prefix("").items()}
    finally:
        probe.destroy_node()
    # rclpy declares its own (use_sim_time, ...) on every node, given or not: left out.
    return {n: v for n, v in given.items() if n not in BUILTIN_PARAMETERS}


def attach(node: Node, node_options: Mapping[str, Any]) -> None:
    """Record what ``node`` (just built with ``node_options``) was given; call before :func:`declare`."""
    options = {**node_options, "namespace": node.get_namespace(), "context": node.context}
    _GIVEN[node] = overrides(node.get_name(), options)


def given(node: Node) -> dict[str, Any]:
    """The overrides ``node`` was given (:func:`attach`).

    A node never attached is probed with its name, namespace and context alone: right for
    one built without ``parameter_overrides`` or ``cli_args`` (what ``run_node`` builds).
    """
    found = _GIVEN.get(node)
    if found is None:
        attach(node, {})
        found = _GIVEN[node]
    return found


def _coerce_override(value: Any, p: params.Parameter) -> Any:
    """An override of a float parameter given as an int or a float's text, as a double (else None)."""
    if p.kind is not float:
        return None
    coerced: Any = None
    if p.is_array and (isinstance(value, list | tuple) or type(value).__name__ == "array"):
        items = [_as_float(v) for v in value]
        if items and all(x is not None for x in items) and any(not isinstance(v, float) for v in value):
            coerced = items
    elif not p.is_array and not isinstance(value, float):
        coerced = _as_float(value)
    return coerced


def refuse_undeclared(node: Node) -> None:
    """ConfigError naming the first override ``node`` did not declare, and the closest valid name."""
    unknown = sorted(
        name for name in given(node)
        if not node.has_parameter(name) and name not in BUILTIN_PARAMETERS and not name.startswith(BUILTIN_PREFIXES)
    )
    if unknown:
        known = sorted(set(node.get_parameters_by_prefix("")) - BUILTIN_PARAMETERS)
        raise params.ConfigError(
            unknown[0], params.unknown_message(unknown[0], known, f"not a parameter of node '{node.get_name()}'"),
            f"node '{node.get_name()}'",
        )


def declare(node: Node, cls: type[Any], defaults: Mapping[str, Any] | None = None,
            read_only: frozenset[str] = frozenset()) -> None:
    """Declare every parameter of config class ``cls`` on ``node``."""
    defaults = defaults or {}
    overridden = given(node)
    for p in params.schema(cls):
        if node.has_parameter(p.name):
            continue
        descriptor = _descriptor(p, p.name in read_only)
        coerced = _coerce_override(overridden[p.name], p) if p.name in overridden else None
        if coerced is not None:  # declared with the double it spells, the override itself ignored
            node.declare_parameter(p.name, coerced, descriptor, ignore_override=True)
        else:
            node.declare_parameter(p.name, _ros_value(defaults.get(p.name, p.default)), descriptor)


def values(node: Node, cls: type[Any]) -> dict[str, Any]:
    """The current values of ``cls``'s parameters on ``node``, arrays as tuples (unvalidated)."""
    return {p.name: _python_value(node.get_parameter(p.name).value) for p in params.schema(cls)}


def read(node: Node, cls: type[T]) -> T:
    """The validated config of ``cls`` from ``node``'s parameters (ConfigError if invalid).

    A node declares all its parameters before it reads any, so an override still
    undeclared here is a mistake: refused (:func:`refuse_undeclared`) before the node
    does anything with its configuration; so is a ``-p`` of the command line its context
    was initialised with (:func:`record_command_line`) that did not take.
    """
    refuse_undeclared(node)
    check_command_line(node, _COMMAND_LINES.get(node.context, ()), {p.name for p in params.schema(cls)})
    return params.parse(cls, values(node, cls), f"node '{node.get_name()}'")


def changed_names(before: Any, after: Any, cls: type[Any]) -> frozenset[str]:
    """Names of the fields of ``cls`` whose value differs between configs ``before`` and ``after``."""
    return frozenset(p.name for p in params.schema(cls) if getattr(before, p.name) != getattr(after, p.name))


def validate_on_set(node: Node, cls: type[T], apply: Callable[[T, frozenset[str]], None] | None = None,
                    check: Callable[[T], None] | None = None) -> None:
    """Refuse a set that makes ``cls``'s config invalid; after an accepted one, ``apply`` what changed.

    Two rclpy callbacks: the on-set callback only validates (a refused set changes
    nothing: no parameter, no state of the node); the post-set callback, run once the
    values are stored, calls ``apply(config, changed)`` with the new config and the
    names of the fields whose value changed, and only when there is one (setting a
    parameter to its current value, or one that is not ``cls``'s such as
    ``use_sim_time``, applies nothing). ``check`` (ConfigError when refused) adds what the
    config alone cannot tell, e.g. one value per joint of the law.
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
            config = params.parse(cls, current, source)
            if check is not None:
                check(config)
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


def store(node: Node, values: Mapping[str, Any]) -> None:
    """Set ``node``'s declared parameters to ``values``, what the node made of them (e.g. sized to its
    arm's joints), so that they read back as the node runs them; before any on-set callback refuses."""
    results = node.set_parameters([RosParameter(name, value=_ros_value(v)) for name, v in values.items()])
    for name, result in zip(values, results, strict=True):
        if not result.successful:
            raise params.ConfigError(name, f"could not be stored: {result.reason}", f"node '{node.get_name()}'")


def refuse_changes(node: Node, why: str) -> None:
    """Refuse every parameter set on ``node`` at run time (its parameters are read once, at start-up)."""

    def on_set(changes: list[RosParameter[Any]]) -> SetParametersResult:
        names = ", ".join(change.name for change in changes)
        return SetParametersResult(successful=False, reason=f"{why} ({names})")

    node.add_on_set_parameters_callback(on_set)


def _ros_rules(args: Sequence[str]) -> list[str]:
    """The ``-p``/``--param`` rules of the ``--ros-args`` parts of ``args``, in order."""
    rules: list[str] = []
    inside = False
    words = iter(args)
    for word in words:
        if word == "--ros-args":
            inside = True
        elif word == "--":
            inside = False
        elif inside and word in ("-p", "--param"):
            rule = next(words, None)
            if rule is not None:
                rules.append(rule)
    return rules


def _same(wanted: Any, actual: Any) -> bool:
    """Whether the value rcl parsed from a rule's text (``wanted``, as YAML) is ``actual``."""
    if isinstance(actual, bool) or isinstance(wanted, bool):
        return bool(wanted == actual)
    if isinstance(actual, float):
        number = _as_float(wanted)
        return number is not None and bool(number == actual or (math.isnan(number) and math.isnan(actual)))
    if isinstance(actual, list | tuple) or type(actual).__name__ == "array":
        return isinstance(wanted, list) and len(wanted) == len(actual) and all(
            _same(w, a) for w, a in zip(wanted, actual, strict=True))
    return bool(wanted == actual) or str(wanted) == str(actual)


def record_command_line(context: Context, args: Sequence[str]) -> None:
    """Remember the arguments ``context`` was initialised with (``rclpy.init(args=...)``): :func:`read` checks them."""
    _COMMAND_LINES[context] = tuple(args)


def check_command_line(node: Node, args: Sequence[str], names: Collection[str] | None = None) -> None:
    """ConfigError for a ``-p`` of ``args`` (the process's command line) that ``node`` did not take.

    Only the parameters ``names`` (default: every one the rules name) are looked at.

    A rule ``name:=value`` is for every node, ``<node>:name:=value`` for that node alone
    (which wins over the other). rcl lets a ``--params-file`` section for the node beat a
    rule for every node once a ``/**`` section came before it; the error says so and names
    the rule that takes.
    """
    wanted: dict[str, tuple[str, str]] = {}  # name -> (rule, value text); the node's own rules last
    for rule in _ros_rules(args):
        target, sep, text = rule.partition(":=")
        if not sep:
            continue
        prefix, colon, name = target.rpartition(":")
        if colon and prefix != node.get_name():
            continue
        if colon or name not in wanted or ":" not in wanted[name][0].partition(":=")[0]:
            wanted[name] = (rule, text)
    for name, (rule, text) in wanted.items():
        if names is not None and name not in names:
            continue
        if not node.has_parameter(name):
            continue  # refused as undeclared, or a parameter another node of the process declares
        try:
            value = safe_yaml.load(text)
        except yaml.YAMLError:
            value = text
        actual = _python_value(node.get_parameter(name).value)
        if not _same(value, actual):
            raise params.ConfigError(
                name, f"-p {rule} did not take: the node has {actual!r}, from a --params-file section for "
                      f"'{node.get_name()}', which rcl applies after the rules for every node (/**) once a /** "
                      f"file came first; give -p {node.get_name()}:{name}:={text} instead "
                      "(docs/ros-parameters.md)", f"node '{node.get_name()}'")
