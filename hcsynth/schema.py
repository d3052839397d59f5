"""The spec as a JSON Schema (draft 2020-12) for editors: completion and first checks.

Built from the spec's own description (each key's :class:`hcsynth.spec.Key`: its kind,
range, choices and unit; the laws' parameters), so the keys it knows are the keys the
parser accepts. It checks structure, types and simple ranges; what needs the whole spec
(the number of poles of a law, a force limit above the operating force, a design that can
be made) is left to ``hcsynth design``. ``hcsynth schema`` prints it; docs/spec.schema.json
is a copy.
"""

from __future__ import annotations

import json

from .distributions import FAMILIES
from .physics.laws import EXPONENT_RANGE, LAWS
from .spec import MAX_SCHEDULE_POINTS, NAME_PATTERN, Key, Spec, is_required, keys_of, tree_of

POSITIVE = {"type": "number", "exclusiveMinimum": 0}
NONNEG = {"type": "number", "minimum": 0}
NUMBER = {"type": "number"}
POLE = {"oneOf": [{"type": "number", "exclusiveMaximum": 0},
                  {"type": "string", "pattern": r"^\s*[-+]?[0-9.eE+-]+\s*[-+]\s*[0-9.eE+-]+j\s*$"}],
        "description": "a continuous pole [rad/s] with real part < 0; complex ones as strings '-4+3j'"}
SIGNED = {"positive": POSITIVE, "nonneg": NONNEG, "": NUMBER}


def _number(k: Key) -> dict:
    out = dict(SIGNED[k.sign])
    if k.low is not None:
        out.pop("exclusiveMinimum", None)
        out["minimum"] = k.low
    if k.high is not None:
        out["maximum"] = k.high
    return out


def _dist(item: dict, integer: bool = False) -> dict:
    """A value of ``item`` or {dist: ..., parameters} drawing such values (a delay: a whole number
    of samples, fixed or a choice; as the parser)."""
    forms = [item, {"type": "object", "required": ["dist", "values"], "additionalProperties": False,
                    "properties": {"dist": {"const": "choice"}, "values": {"type": "array", "minItems": 1,
                                                                           "maxItems": 10000, "items": item}}}]
    if integer:
        return {"oneOf": forms}
    for kind, family in FAMILIES.items():
        a, b = family.keys
        forms.append({"type": "object", "required": ["dist", a, b], "additionalProperties": False,
                      "properties": {"dist": {"const": kind}, a: NUMBER if family.a_any else item,
                                     b: item if family.b_sign == "item" else NONNEG}})
    return {"oneOf": forms}


def _contact(designable_only: bool = True) -> dict:
    forms = []
    for name, law in LAWS.items():
        if designable_only and not law.designable:
            continue
        exponent = {"type": "number", "minimum": EXPONENT_RANGE[0], "maximum": EXPONENT_RANGE[1]}
        props = {"model": {"const": name}, **{k: exponent if k in law.exponents else POSITIVE for k in law.parameters}}
        if law.variants:
            props["damping_exponent"] = {"enum": list(law.variants)}
        forms.append({"type": "object", "required": ["model", *law.parameters], "additionalProperties": False,
                      "properties": props})
    return {"oneOf": forms}


def _uncertain_tissue() -> dict:
    names = sorted({k for law in LAWS.values() if law.designable for k in law.parameters})
    return {"oneOf": [
        {"type": "object", "required": ["population"], "additionalProperties": False,
         "properties": {"population": {"type": "string", "description": "a YAML file of contact blocks"}}},
        {"type": "object", "additionalProperties": False, "not": {"required": ["population"]},
         "properties": {"model": {"enum": [k for k, v in LAWS.items() if v.designable]},
                        **{k: _dist(POSITIVE) for k in names}}}]}


def _within(k: Key) -> dict:
    """A drawn number's values: its sign, or the range every draw must lie in."""
    if k.within is None:
        return _number(k)
    return {"type": "number", "minimum": k.within[0], "maximum": k.within[1]}


def _delay(k: Key) -> dict:
    return {"type": "integer", "minimum": 0, "maximum": k.most}


#: the JSON Schema of each kind of key (hcsynth.spec.Key.kind)
KINDS = {
    "name": lambda k: {"type": "string", "pattern": NAME_PATTERN.pattern},
    "number": _number,
    "integer": lambda k: {"type": "integer", "minimum": k.low, "maximum": k.high},
    "choice": lambda k: {"enum": list(k.choices)},
    "delay": _delay,
    "poles": lambda k: ({"type": "array", "items": POLE, "minItems": 2, "maxItems": 3} if k.per_state
                        else {"type": "array", "items": POLE}),
    "schedule": lambda k: {"type": "array", "items": POSITIVE, "minItems": 2, "maxItems": MAX_SCHEDULE_POINTS},
    "contact": lambda k: _contact(),
    "dist": lambda k: _dist(_delay(k) if k.integer else _within(k), integer=k.integer),
    "tissue_box": lambda k: _uncertain_tissue(),
    "surface": lambda k: _surface(),
    "requirements": lambda k: {"type": "array", "items": {"oneOf": [
        {"type": "string"},
        {"type": "object", "required": ["require"], "additionalProperties": False,
         "properties": {"id": {"type": "string"}, "text": {"type": "string"}, "require": {"type": "string"}}}]}},
    "motion": lambda k: {"type": "object", "required": ["frequencies"], "additionalProperties": False,
                         "properties": {"frequencies": {"type": "array", "items": POSITIVE, "minItems": 1},
                                        "harmonics": {"type": "integer", "minimum": 1, "maximum": 8},
                                        "Q": POSITIVE}},
}


def _surface() -> dict:
    wave = {"type": "object", "required": ["amplitude", "frequency"], "additionalProperties": False,
            "properties": {"amplitude": {"type": "number", "minimum": -1.0, "maximum": 1.0, "description": "[m]"},
                           "frequency": {"type": "number", "exclusiveMinimum": 0, "description": "[Hz]"},
                           "phase": {"type": "number", "description": "[rad]"}}}
    return {"type": "object", "additionalProperties": False,
            "properties": {"motion": {"type": "array", "items": wave},
                           "file": {"type": "string", "description": "CSV with the header t,x (s, m)"}}}


def _describe(k: Key) -> str:
    if k.schema:
        return k.schema
    return f"[{k.unit}]" if k.unit not in ("–", "") else ""


def _leaf(k: Key) -> dict:
    if k.kind == "section":
        return _section(k.section, tree_of(k.section))
    out = KINDS[k.kind](k)
    text = _describe(k)
    return dict(out, description=text) if text and "description" not in out else out


def _section(cls: type, tree: dict) -> dict:
    ks = keys_of(cls)
    props = {yaml_key: (_section(cls, node) if isinstance(node, dict) else _leaf(ks[node]))
             for yaml_key, node in tree.items()}
    return {"type": "object", "required": [k for k, v in tree.items() if is_required(cls, v)],
            "additionalProperties": False, "properties": props}


def schema() -> dict:
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema",
           "$id": "https://hcsynth.invalid/spec.schema.json",
           "title": "hcsynth spec",
           "description": "A robot-tissue force-control task (docs/spec.md). Structure and simple ranges; "
                          "`hcsynth design` checks the rest."}
    return out | _section(Spec, tree_of(Spec))


def schema_text() -> str:
    return json.dumps(schema(), indent=2) + "\n"
