"""Reading YAML as YAML 1.2 and JSON read numbers, and refusing duplicate keys.

PyYAML's ``safe_load`` follows YAML 1.1: ``1e-6`` is a string (its float needs a dot and a
signed exponent), ``03720`` is octal, ``33:20`` is base 60. :func:`load` uses a SafeLoader
whose int and float resolvers are YAML 1.2's core schema (decimal integers; floats with an
optional fraction and exponent, .inf and .nan), and which refuses a key given twice,
naming it and both lines. Only plain data is constructed (no tags that build objects).
"""

from __future__ import annotations

import re

import yaml


class DuplicateKeyError(yaml.YAMLError):
    def __init__(self, key, first: int, second: int):
        super().__init__(f"the key {key!r} twice (lines {first} and {second})")
        self.key, self.first, self.second = key, first, second


class Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 numbers and no duplicate keys."""


# drop YAML 1.1's int and float resolvers, then add YAML 1.2 core schema's
Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Loader.add_implicit_resolver("tag:yaml.org,2002:int", re.compile(r"^[-+]?[0-9]+$"), list("-+0123456789"))
Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
    list("-+.0123456789"))


def _int(loader, node):
    return int(loader.construct_scalar(node))


def _float(loader, node):
    text = loader.construct_scalar(node).lower()
    if text.endswith("inf"):
        return float("-inf") if text.startswith("-") else float("inf")
    return float("nan") if text == ".nan" else float(text)


def _mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        line = key_node.start_mark.line + 1
        try:
            hashable = key in seen
        except TypeError:
            hashable = False
        if hashable:
            raise DuplicateKeyError(key, seen[key], line)
        try:
            seen[key] = line
        except TypeError:
            pass
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


Loader.add_constructor("tag:yaml.org,2002:int", _int)
Loader.add_constructor("tag:yaml.org,2002:float", _float)
Loader.add_constructor("tag:yaml.org,2002:map", lambda loader, node: _mapping(loader, node, deep=True))


def load(text):
    """Parse YAML text (or a stream) into plain data, YAML 1.2 numbers, no duplicate keys."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a SafeLoader subclass: plain data only
