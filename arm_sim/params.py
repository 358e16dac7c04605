"""Typed, validated configuration read from ROS 2 parameter files.

Configuration flows one way: a ROS 2 parameter file (``<node>: ros__parameters: ...``)
or ROS parameters -> :func:`parse` -> a frozen dataclass -> the constructors.

A config class is a frozen dataclass whose fields carry a :func:`param` spec in their
metadata (description, range, choices). The same spec validates YAML files, command-line
overrides and, in the ROS nodes, builds the parameter descriptors, so a limit is written
once. No rclpy here.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

from arm_sim import safe_yaml
from arm_sim.errors import ArmControllerError

ParamValue = bool | int | float | str | tuple[float, ...] | tuple[str, ...]

_SPEC_KEY = "arm_param"
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1  # a ROS integer parameter is an int64


_SPECIAL_FLOATS = {".inf": math.inf, "+.inf": math.inf, "-.inf": -math.inf, ".nan": math.nan}


def load_yaml(text: str) -> Any:
    """:func:`arm_sim.safe_yaml.load`: no aliases, no duplicate keys, YAML 1.2 floats."""
    return safe_yaml.load(text)


def as_float(text: str) -> float | None:
    """The number a string spells in YAML 1.2 or for Python's ``float()``, else None."""
    word = text.strip()
    special = _SPECIAL_FLOATS.get(word.lower())
    if special is not None:
        return special
    try:
        return float(word)
    except ValueError:
        return None


def closest(name: str, known: Sequence[str]) -> str | None:
    """The known name nearest to ``name`` (difflib), or None when none is near."""
    matches = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return matches[0] if matches else None


def unknown_message(name: str, known: Sequence[str], what: str = "unknown parameter") -> str:
    """``unknown parameter; closest valid: 'kp' (known: ...)`` for a name not in ``known``."""
    near = closest(name, known)
    hint = f"; closest valid: '{near}'" if near else ""
    return f"{what}{hint} (known: {', '.join(sorted(known))})"


class ConfigError(ArmControllerError, ValueError):
    """A configuration value is unknown, of the wrong type or out of range.

    ``str(error)`` is one line naming the source, the key and what is allowed.
    """

    def __init__(self, key: str, message: str, source: str = "") -> None:
        self.key = key
        self.message = message
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}parameter '{key}': {message}")


@dataclass(frozen=True)
class Tune:
    """How ``arm-tune`` may search a parameter (``param(..., tune=Tune(...))``).

    A number (per joint when the parameter is an array) in ``[low, high]``, on a log scale
    unless ``log`` is False; a parameter with ``choices`` is searched over them and needs
    no range. ``symbol`` names it in ``--range`` and in the study (default: the field's
    name), e.g. the paper's ``rho`` for ``tde_error_bound``. ``default`` True: searched
    unless told otherwise; False: only when asked for (``arm-tune --tune NAME``).
    """

    low: float = 0.0
    high: float = 0.0
    log: bool = True
    symbol: str = ""
    default: bool = True


@dataclass(frozen=True)
class ParamSpec:
    """What one parameter may hold. Ranges are closed unless ``*_open`` is set."""

    description: str
    minimum: float | None = None
    maximum: float | None = None
    minimum_open: bool = False
    maximum_open: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None  # arrays only: required number of elements
    per_joint: bool = False  # arrays only: one element per joint of the arm (the config's validate checks it)
    tune: Tune | None = None  # how arm-tune may search it; None: never tuned

    def allowed(self, kind: type | str) -> str:
        """Human-readable statement of the allowed values."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        name = kind if isinstance(kind, str) else kind.__name__
        if self.minimum is None and self.maximum is None:
            bounds = ""
        else:
            lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
            hi = "inf" if self.maximum is None else f"{self.maximum:g}"
            left = "(" if self.minimum_open or self.minimum is None else "["
            right = ")" if self.maximum_open or self.maximum is None else "]"
            bounds = f" in {left}{lo}, {hi}{right}"
        if self.length is not None or self.per_joint:
            what = (f"a list of {self.length} {name}s" if self.length is not None
                    else f"a list of {name}s, one per joint")
            return f"{what}, each{bounds}" if bounds else what
        article = "an" if name[0] in "aeiou" else "a"
        return f"{article} {name}{bounds}"

    def in_range(self, x: float) -> bool:
        """Whether ``x`` is finite and within [minimum, maximum] (open ends as specified)."""
        if not math.isfinite(x):
            return False
        if self.minimum is not None and (x < self.minimum or (self.minimum_open and x == self.minimum)):
            return False
        return not (
            self.maximum is not None and (x > self.maximum or (self.maximum_open and x == self.maximum))
        )


def param(description: str, **limits: Any) -> dict[str, ParamSpec]:
    """Field metadata: ``x: float = field(default=1.0, metadata=param("...", minimum=0))``."""
    return {_SPEC_KEY: ParamSpec(description, **limits)}


@dataclass(frozen=True)
class Parameter:
    """One declared parameter of a config class: name, default, element type and spec."""

    name: str
    default: ParamValue
    kind: type  # bool, int, float or str; for arrays the element type
    is_array: bool
    spec: ParamSpec

    def check(self, value: Any, source: str = "") -> ParamValue:
        """Return ``value`` coerced to this parameter's type, or raise :class:`ConfigError`."""
        allowed = self.spec.allowed(self.kind)
        if self.is_array:
            if isinstance(value, str) or not isinstance(value, Sequence):
                raise ConfigError(self.name, f"got {value!r}; expected {allowed}", source)
            items = tuple(self._scalar(v, allowed, source) for v in value)
            if self.spec.length is not None and len(items) != self.spec.length:
                raise ConfigError(
                    self.name, f"got {len(items)} values; expected {allowed}", source
                )
            return items  # type: ignore[return-value]
        return self._scalar(value, allowed, source)

    def _scalar(self, value: Any, allowed: str, source: str) -> bool | int | float | str:
        kind = self.kind
        ok: bool
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind is float:
            if isinstance(value, str) and as_float(value) is not None:
                value = as_float(value)  # a float spelled as text (quoted, or by a YAML 1.1 reader)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if ok:
                value = float(value)
        else:
            ok = isinstance(value, str)
        if not ok:
            raise ConfigError(self.name, f"got {value!r}; expected {allowed}", source)
        if kind is str and self.spec.choices and value not in self.spec.choices:
            raise ConfigError(self.name, f"got {value!r}; expected {allowed}", source)
        if kind is int and not INT64_MIN <= value <= INT64_MAX:
            raise ConfigError(self.name, f"got {value!r}; expected {allowed} (a ROS integer is 64-bit: "
                              f"at most {INT64_MAX})", source)
        if kind in (int, float) and not self.spec.in_range(float(value)):
            raise ConfigError(self.name, f"got {value!r}; expected {allowed}", source)
        return value  # type: ignore[no-any-return]


def _element_kind(annotation: Any) -> tuple[type, bool]:
    """(element type, is_array) of a field annotated bool/int/float/str or tuple[...] of those."""
    text = str(annotation if isinstance(annotation, str) else getattr(annotation, "__name__", annotation))
    kinds: dict[str, type] = {"bool": bool, "int": int, "float": float, "str": str}
    if text in kinds:
        return kinds[text], False
    if text.startswith("tuple[") and text.endswith("]"):
        first = text[len("tuple["):-1].split(",", maxsplit=1)[0].strip()
        if first in ("float", "str"):
            return kinds[first], True
    raise TypeError(f"unsupported parameter annotation {annotation!r}")


def schema(cls: type) -> tuple[Parameter, ...]:
    """The declared parameters of a config dataclass, in field order."""
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(_SPEC_KEY)
        if spec is None:
            continue
        kind, is_array = _element_kind(f.type)
        factory: Any = f.default_factory
        default = f.default if f.default is not dataclasses.MISSING else factory()
        out.append(Parameter(f.name, default, kind, is_array, spec))
    return tuple(out)


T = TypeVar("T")


def parse(cls: type[T], values: Mapping[str, Any], source: str = "") -> T:
    """Build config ``cls`` from ``values``; unknown keys and bad values raise ConfigError.

    Keys missing from ``values`` take the field defaults. After construction the class's
    ``validate()`` (if any) checks relations between fields (e.g. alpha > p/l).
    """
    params = {p.name: p for p in schema(cls)}
    unknown = sorted(set(values) - set(params))
    if unknown:
        raise ConfigError(unknown[0], unknown_message(unknown[0], list(params)), source)
    kwargs = {name: params[name].check(value, source) for name, value in values.items()}
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ConfigError as exc:
            raise ConfigError(exc.key, exc.message, source) from None
    return obj


def check_joint_lengths(obj: Any, joints: int, source: str = "", names: str = "") -> None:
    """Every ``per_joint`` field of config ``obj`` has ``joints`` values, else a ConfigError naming it.

    With ``names`` (the field that names the joints, e.g. ``joint_names``): when every
    per-joint field has the same other number of values, the error names ``names``."""
    fields = [p for p in schema(type(obj)) if p.spec.per_joint and p.name != names]
    wrong = [p for p in fields if len(getattr(obj, p.name)) != joints]
    if not wrong:
        return
    lengths = {len(getattr(obj, p.name)) for p in fields}
    if names and len(lengths) == 1:
        (count,) = lengths
        given = list(getattr(obj, names))
        raise ConfigError(names, f"got {len(given)} values {given!r}; expected a list of {count} strs, "
                                 f"one per joint ({', '.join(p.name for p in fields)} have {count} values)", source)
    p = wrong[0]
    value = list(getattr(obj, p.name))
    raise ConfigError(p.name, f"got {len(value)} values {value!r}; expected a list of {joints} "
                              f"{p.kind.__name__}s, one per joint", source)


def to_parameters(obj: Any) -> dict[str, ParamValue]:
    """The parameter values of a config object (inverse of :func:`parse`)."""
    return {p.name: getattr(obj, p.name) for p in schema(type(obj))}


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any]) -> None:
    # ROS 2 parameter files may nest: {a: {b: 1}} is the parameter "a.b".
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _flatten(name + ".", value, out)
        else:
            out[name] = value


def node_sections(data: Mapping[Any, Any], node: str, source: str = "") -> list[str]:
    """The keys of ``data`` that name ``node`` in a namespace (``/arm/plant``, ``/**/plant``), at most one.

    A graph under a namespace writes its nodes' files with their fully qualified names
    (rcl gives a ``plant`` section only to the node ``/plant``). ConfigError when two
    sections name the node in different namespaces (which one is meant?)."""
    keys = [k for k in data if isinstance(k, str) and k.startswith("/") and k.count("/") > 1
            and k.rsplit("/", 1)[1] == node]
    if len(keys) > 1:
        raise ConfigError("<file>", f"sections {', '.join(repr(k) for k in keys)} all name node '{node}': keep one",
                          source)
    return keys


def read_parameter_file(path: str | Path, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` (or of the ``/**`` wildcard) in a ROS 2 file.

    A section for ``node`` under a namespace (``/arm/plant``) is ``node``'s too.

    Raises ConfigError naming the file when it cannot be read or has no such section.
    """
    path = Path(path)
    source = str(path)
    try:
        data = load_yaml(path.read_text())
    except OSError as exc:
        raise ConfigError("<file>", f"cannot read: {exc.strerror}", source) from None
    except safe_yaml.RefusedYamlError as exc:
        raise ConfigError(exc.key or "<file>", str(exc), source) from None
    except yaml.YAMLError as exc:
        raise ConfigError("<file>", f"not valid YAML ({exc.__class__.__name__})", source) from None
    if not isinstance(data, Mapping):
        raise ConfigError("<file>", "expected a mapping '<node>: ros__parameters: ...'", source)
    out: dict[str, Any] = {}
    found = False
    for key in ("/**", node, "/" + node, *node_sections(data, node, source)):
        section = data.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or not isinstance(
            section.get("ros__parameters", {}), Mapping
        ):
            raise ConfigError("<file>", f"section '{key}' has no 'ros__parameters' mapping", source)
        _flatten("", section.get("ros__parameters", {}), out)
        found = True
    if not found:
        raise ConfigError(
            "<file>", f"no section for node '{node}' (nor '/**'); has: {', '.join(map(str, data))}",
            source,
        )
    return out


SHARED_FILE = "model.yaml"  # beside the nodes' files: the '/**' section of what several nodes share


def read_shared(directory: str | Path, shared: type) -> dict[str, Any]:
    """The ``/**`` section of ``directory/model.yaml`` ({} when there is no such file).

    Every key must be a field of ``shared`` (the nominal model): a mistyped name is
    refused (ConfigError naming the file and the closest field), never dropped.
    """
    path = Path(directory) / SHARED_FILE
    if not path.exists():
        return {}
    values = read_parameter_file(path, "/**")
    known = [p.name for p in schema(shared)]
    for key in values:
        if key not in known:
            raise ConfigError(key, unknown_message(key, known, f"not a parameter of {shared.__name__}"), str(path))
    return values


def read_node_file(path: str | Path, node: str, cls: type, shared: type,
                   directory: str | Path | None = None) -> dict[str, Any]:
    """``node``'s parameters for ``cls``: the shared section of ``directory``, then ``path``'s own.

    Of the shared section (:func:`read_shared`; ``directory`` defaults to ``path``'s)
    only ``cls``'s fields are taken, so a config without model fields takes none of it;
    a value in ``path`` wins over it.
    """
    path = Path(path)
    names = {p.name for p in schema(cls)}
    shared_values = read_shared(path.parent if directory is None else directory, shared)
    values = {k: v for k, v in shared_values.items() if k in names}
    values.update(read_parameter_file(path, node))
    return values


def load(cls: type[T], path: str | Path, node: str, overrides: Mapping[str, Any] | None = None) -> T:
    """Read ``node``'s parameters from ``path``, apply ``overrides``, and parse into ``cls``."""
    values = read_parameter_file(path, node)
    values.update(overrides or {})
    return parse(cls, values, str(path))
