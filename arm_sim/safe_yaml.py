"""The one YAML loader of arm_sim and arm_controller: plain data, nothing that can explode.

Every YAML file the tools read (parameter files, a bag's ``metadata.yaml``, the QoS
profiles in an MCAP channel, the parameter files beside a bag) goes through
:func:`load`. It is PyYAML's ``SafeLoader`` (no Python objects) with these changes:

- an alias (``*name``) is refused: a file of parameters or bag metadata needs none, and
  aliases of aliases ("billion laughs") make a few hundred bytes stand for 10^9 values,
  which any later walk over the data (printing, comparing, converting) never finishes;
- a key given twice in one mapping is refused, naming the key and both lines (PyYAML
  keeps the last silently);
- collections nested more than :data:`MAX_DEPTH` deep are refused (PyYAML's scanner takes
  time quadratic in the nesting of ``[[[...``: 12 s for 3000 levels);
- every YAML 1.2 float spelling is a float (``1e6``, ``-.5``: strings in PyYAML's YAML 1.1).

(The nodes' ``--params-file`` is parsed by rcl, which refuses aliases itself.)

A refusal is a :class:`RefusedYamlError`, a ``yaml.YAMLError`` (callers that catch those
report it as unreadable YAML); its message is one line with the line number(s).
"""

from __future__ import annotations

import re
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node

__all__ = ["RefusedYamlError", "load"]

# YAML 1.2 (core schema) and Python spell floats that PyYAML's YAML 1.1 resolver reads as
# strings: an exponent without sign or dot (1e6, 1.0e6, 1E-3), a signed leading dot (-.5).
_FLOAT_12 = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+|\.[0-9_]+(?:[eE][-+]?[0-9]+)?"
    r"|[0-9][0-9_]*\.[0-9_]*)$"
)
_MERGE_TAG = "tag:yaml.org,2002:merge"
MAX_DEPTH = 100  # nested collections; deeper is refused (PyYAML recurses per level, and slows down)


class RefusedYamlError(yaml.YAMLError):
    """A YAML document refused by :func:`load` (an alias, a duplicate key, too deep);
    ``key`` is the duplicated key, if that is the reason."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class _Loader(yaml.SafeLoader):
    """SafeLoader without aliases or duplicate keys, with YAML 1.2 floats."""

    _depth = 0

    def fetch_flow_collection_start(self, token_class: Any) -> None:
        # Checked in the scanner: it takes time quadratic in the flow nesting ([[[[...).
        if self.flow_level >= MAX_DEPTH:
            raise RefusedYamlError(f"line {self.line + 1}: collections nested more than {MAX_DEPTH} deep refused")
        super().fetch_flow_collection_start(token_class)  # type: ignore[misc]

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise RefusedYamlError(f"line {event.start_mark.line + 1}: YAML alias *{event.anchor} refused "
                                   "(aliases are not accepted here: write the value out)")
        if self.check_event(yaml.CollectionStartEvent):
            if self._depth >= MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1  # type: ignore[no-untyped-call]
                raise RefusedYamlError(f"line {line}: collections nested more than {MAX_DEPTH} deep refused")
            self._depth += 1
            try:
                return super().compose_node(parent, index)  # type: ignore[no-any-return]
            finally:
                self._depth -= 1
        return super().compose_node(parent, index)  # type: ignore[no-any-return]

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _value in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: SafeConstructor refuses it below
                continue
            if first is not None:
                raise RefusedYamlError(f"duplicate key {key!r} at lines {first} and {line} "
                                       "(a key may be given once per mapping)", str(key))
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def load(text: str | bytes) -> Any:
    """The data of one YAML document, loaded safely (see the module docstring).

    Raises ``yaml.YAMLError``: :class:`RefusedYamlError` for what is refused here."""
    return yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: safe
