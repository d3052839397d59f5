"""The spec as a JSON Schema (draft 2020-12) for editors: completion and first checks.

Built from the parser's own tables (``hcsynth.spec.KEYS``, the laws' parameters, the
choices and bounds), so the keys it knows are the keys the parser accepts. It checks
structure, types and simple ranges; what needs the whole spec (the number of poles of a
law, a force limit above the operating force, a design that can be made) is left to
``hcsynth design``. ``hcsynth schema`` prints it; docs/spec.schema.json is a copy.
"""

from __future__ import annotations

import json

from .physics.laws import EXPONENT_RANGE, LAWS
from .distributions import FAMILIES, SIGMAS
from .spec import (GAINS, INITIAL_STATES, KEYS, MAX_DELAY_SAMPLES,
                   MAX_DESIGN_DELAY_SAMPLES, MAX_SAMPLES, ROBOT_GAIN_RANGE,
                   MAX_SCHEDULE_POINTS, MIN_SAMPLE_TIME, NAME_PATTERN, PRECISIONS, REFERENCE_FILTERS, SCHEDULE_ON)

POSITIVE = {"type": "number", "exclusiveMinimum": 0}
NONNEG = {"type": "number", "minimum": 0}
NUMBER = {"type": "number"}
DELAY = {"type": "integer", "minimum": 0, "maximum": MAX_DELAY_SAMPLES}
POLE = {"oneOf": [{"type": "number", "exclusiveMaximum": 0},
                  {"type": "string", "pattern": r"^\s*[-+]?[0-9.eE+-]+\s*[-+]\s*[0-9.eE+-]+j\s*$"}],
        "description": "a continuous pole [rad/s] with real part < 0; complex ones as strings '-4+3j'"}

#: the type of every key of the fixed sections (the section keys themselves are built below)
LEAVES = {
    "name": {"type": "string", "pattern": NAME_PATTERN.pattern, "description": "C prefix of every symbol"},
    "sample_time": {"type": "number", "minimum": MIN_SAMPLE_TIME, "maximum": 1.0, "description": "Ts [s]"},
    "robot.velocity_damping": dict(NONNEG, description="Kv [1/s]"),
    "robot.delay_samples": dict(DELAY, maximum=MAX_DESIGN_DELAY_SAMPLES,
                                description="the known loop delay to design for [samples]"),
    "operating_point.force": dict(POSITIVE, description="F_d [N]: the linearization point"),
    "operating_point.indentation_max": dict(POSITIVE, description="the deepest indentation the law was "
                                                                  "identified on [m]"),
    "operating_point.schedule": {"type": "array", "items": POSITIVE, "minItems": 2, "maxItems": MAX_SCHEDULE_POINTS,
                                 "description": "forces [N], increasing, covering operating_point.force: one design "
                                                "each, interpolated (gain scheduling)"},
    "operating_point.schedule_on": {"enum": list(SCHEDULE_ON)},
    "design.poles": {"type": "array", "items": POLE, "minItems": 2, "maxItems": 3,
                     "description": "one per plant state: 2, or 3 for the lag laws"},
    "design.delay_poles": {"type": "array", "items": POLE, "description": "one per sample of robot.delay_samples"},
    "design.reference_filter": {"enum": list(REFERENCE_FILTERS),
                                "description": "plant_zero: r through a first-order filter whose pole cancels the "
                                               "sampled plant's zero (not for the elastic law)"},
    "codegen.precision": {"enum": list(PRECISIONS)},
    "observer.Qx": POSITIVE, "observer.Qp": POSITIVE, "observer.R": POSITIVE,
    "observer.gain": {"enum": list(GAINS)},
    "observer.P0": dict(POSITIVE, description="only with gain: time_varying"),
    "observer.initial_state": {"enum": list(INITIAL_STATES)},
    "limits.u_max": dict(POSITIVE, description="[m/s^2]"),
    "limits.force_max": dict(POSITIVE, description="[N]"),
    "limits.force_valid_max": dict(POSITIVE, description="sensor plausibility bound [N]"),
    "simulation.duration": dict(POSITIVE, description="[s]"),
    "simulation.noise_std": dict(NONNEG, description="[N]"),
    "simulation.seed": {"type": "integer", "minimum": 0},
    "simulation.robot_gain": {"type": "number", "minimum": ROBOT_GAIN_RANGE[0], "maximum": ROBOT_GAIN_RANGE[1]},
    "simulation.velocity_damping": dict(NONNEG, description="the true Kv [1/s]"),
    "simulation.delay_samples": dict(DELAY, description="the true loop delay [samples]"),
    "simulation.sensor_bias": dict(NUMBER, description="[N]"),
    "simulation.reference.initial": dict(POSITIVE, description="[N]"),
    "simulation.reference.final": dict(POSITIVE, description="[N]"),
    "simulation.reference.step_time": dict(NONNEG, description="[s]"),
    "uncertainty.samples": {"type": "integer", "minimum": 1, "maximum": MAX_SAMPLES},
    "uncertainty.seed": {"type": "integer", "minimum": 0, "maximum": 2**63 - 1},
    "uncertainty.overshoot_n": dict(POSITIVE, description="[N]"),
    "uncertainty.certify_sigma": {"type": "number", "exclusiveMinimum": 0, "maximum": SIGMAS,
                                  "description": "hcsynth certify: normal and lognormal ranges truncated at this many "
                                                 "standard deviations (default 3)"},
}


def _dist(item: dict = NUMBER, integer: bool = False) -> dict:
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


DIST_ITEMS = {"uncertainty.robot.gain": {"type": "number", "minimum": ROBOT_GAIN_RANGE[0],
                                         "maximum": ROBOT_GAIN_RANGE[1]}, "uncertainty.robot.velocity_damping": NONNEG,
              "uncertainty.robot.delay_samples": DELAY, "uncertainty.sensor.noise_std": NONNEG,
              "uncertainty.sensor.bias": NUMBER, "uncertainty.reference.final": POSITIVE}
DISTRIBUTED = set(DIST_ITEMS)


def _contact(designable_only: bool) -> dict:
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


def _section(path: str) -> dict:
    required, optional = KEYS[path]
    props = {}
    for key in required + optional:
        full = f"{path}.{key}" if path else key
        if full in KEYS:
            props[key] = _section(full)
        elif full in LEAVES:
            props[key] = LEAVES[full]
        elif full in DISTRIBUTED:
            props[key] = _dist(DIST_ITEMS[full], integer=full.endswith("delay_samples"))
        elif full == "contact":
            props[key] = _contact(True)
        elif full == "simulation.tissue":
            props[key] = _contact(True)
        elif full == "uncertainty.tissue":
            props[key] = _uncertain_tissue()
        else:  # a key of KEYS without a type here: the test of the schema names it
            raise KeyError(full)
    return {"type": "object", "required": list(required), "additionalProperties": False, "properties": props}


def schema() -> dict:
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema",
           "$id": "https://hcsynth.invalid/spec.schema.json",
           "title": "hcsynth spec",
           "description": "A robot-tissue force-control task (docs/spec.md). Structure and simple ranges; "
                          "`hcsynth design` checks the rest."}
    return out | _section("")


def schema_text() -> str:
    return json.dumps(schema(), indent=2) + "\n"
