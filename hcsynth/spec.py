"""Spec loading: YAML in, a validated, immutable :class:`Spec` out.

Every value is typed and range-checked here, so that no later stage sees a value
the user did not mean. The keys are those of docs/spec.md; unknown keys are errors,
because a typo must never be silently ignored. A spec comes from a file
(:func:`load_spec`), from text (:func:`parse_spec`) or from a mapping
(:func:`spec_from_dict`); all three validate the same way, and so does
:meth:`Spec.replace`.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import yaml

from . import yamlio
from .distributions import FAMILIES, SIGMAS, names as distribution_names
from .errors import DesignError, SpecError
from .physics.laws import EXPONENT_RANGE, LAWS, MODEL_PARAMETERS, Contact

NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_]{0,30}$")
#: name endings that would make two controllers' symbols collide (x_active_state is both x's
#: function and x_active's type)
RESERVED_SUFFIXES = ("_active",)
#: plant order of each law that can be designed on (Maxwell cannot)
GAINS = ("steady_state", "time_varying")
INITIAL_STATES = ("zero", "rest")
PRECISIONS = ("double", "float")
MAX_DELAY_SAMPLES = 100  # a true loop delay: its closed loop has this many more states to analyse
MAX_DESIGN_DELAY_SAMPLES = 32  # robot.delay_samples: one placed pole and one observer state per sample
MIN_SAMPLE_TIME = 1e-9  # [s]
MAX_SAMPLES = 10**8
MAX_SIMULATION_SAMPLES = 2 * 10**6  # a simulation's arrays stay under ~120 MB
SCHEDULE_ON = ("estimate", "reference")
REFERENCE_FILTERS = ("none", "plant_zero")  # design.reference_filter (docs/method.md, "The reference filter")
MAX_SCHEDULE_POINTS = 64
CERTIFY_SIGMA = 3.0  # uncertainty.certify_sigma: normal and lognormal parameters certified within +-3 std
ROBOT_GAIN_RANGE = (1e-6, 1e6)  # beyond it no robot is meant, and the arithmetic over- or underflows
#: the keys of every fixed section: (required, optional); read by the parser and the JSON Schema
KEYS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = MappingProxyType({
    "": (("name", "sample_time", "robot", "contact", "operating_point", "design", "observer"),
         ("limits", "simulation", "codegen", "uncertainty")),
    "robot": (("velocity_damping",), ("delay_samples",)),
    "operating_point": (("force",), ("indentation_max", "schedule", "schedule_on")),
    "design": (("poles",), ("delay_poles", "reference_filter")),
    "codegen": ((), ("precision",)),
    "observer": (("Qx", "Qp", "R"), ("gain", "P0", "initial_state")),
    "limits": ((), ("u_max", "force_max", "force_valid_max")),
    "simulation": ((), ("tissue", "duration", "reference", "noise_std", "seed", "robot_gain", "velocity_damping",
                        "delay_samples", "sensor_bias")),
    "simulation.reference": ((), ("initial", "final", "step_time")),
    "uncertainty": ((), ("tissue", "robot", "sensor", "reference", "samples", "seed", "overshoot_n",
                         "certify_sigma")),
    "uncertainty.robot": ((), ("gain", "velocity_damping", "delay_samples")),
    "uncertainty.sensor": ((), ("noise_std", "bias")),
    "uncertainty.reference": ((), ("final",)),
})

_COMPLEX = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*[-+]\s*(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?j\s*$")


@dataclass(frozen=True)
class Observer:
    Qx: float
    Qp: float
    R: float
    gain: str = "steady_state"
    P0: float = 1.0
    initial_state: str = "zero"  # zero: xa(0) = [y0, 0, ..., 0] (docs/method.md) | rest: at rest at y0


@dataclass(frozen=True)
class Limits:
    u_max: float | None = None  # |U| bound [m/s^2]
    force_max: float | None = None  # fault threshold on measured force [N]
    force_valid_max: float | None = None  # plausibility bound on |measured force| [N]: beyond it a sample is ignored


@dataclass(frozen=True)
class Reference:
    initial: float
    final: float
    step_time: float


@dataclass(frozen=True)
class Simulation:
    tissue: Contact
    duration: float
    reference: Reference
    noise_std: float = 0.0
    seed: int = 0
    robot_gain: float = 1.0  # the true U-to-acceleration gain of the axis (1: ideal)
    velocity_damping: float | None = None  # the true Kv [1/s]; None: robot.velocity_damping
    delay_samples: int = 0  # the true loop delay [samples]
    sensor_bias: float = 0.0  # added to the measured force [N]

    def true_velocity_damping(self, designed: float) -> float:
        return designed if self.velocity_damping is None else self.velocity_damping


@dataclass(frozen=True)
class Dist:
    """An uncertain number: ``fixed`` (``a``), ``choice`` (one of ``values``, equally likely),
    or a family of :mod:`hcsynth.distributions` with parameters ``a`` and ``b`` (normal and
    lognormal: the quantity's own mean and standard deviation; uniform: low and high)."""

    kind: str
    a: float = 0.0
    b: float = 0.0
    values: tuple = ()

    def as_data(self):
        if self.kind == "fixed":
            return self.a
        if self.kind == "choice":
            return {"dist": "choice", "values": list(self.values)}
        keys = FAMILIES[self.kind].keys
        return {"dist": self.kind, keys[0]: self.a, keys[1]: self.b}

    @property
    def uncertain(self) -> bool:
        return self.kind != "fixed"

    SIGMAS = SIGMAS

    def support(self) -> tuple[float, float]:
        """The range the draws fall in (an unbounded family: within SIGMAS standard deviations)."""
        if self.kind == "fixed":
            return self.a, self.a
        if self.kind == "choice":
            return float(min(self.values)), float(max(self.values))
        return FAMILIES[self.kind].support(self.a, self.b)


@dataclass(frozen=True)
class Uncertainty:
    """What the robustness analysis draws per sample (docs/spec.md, ``uncertainty``)."""

    tissue_model: str
    tissue: Mapping[str, Dist]  # every parameter of tissue_model (empty with a population)
    population: tuple[Contact, ...]  # tissues drawn uniformly (empty: the parametric tissue)
    population_file: str | None
    gain: Dist
    velocity_damping: Dist
    delay_samples: Dist
    noise_std: Dist
    bias: Dist
    final: Dist
    overshoot_n: float | None  # None: 10 % of each sample's step
    samples: int
    seed: int
    population_depth: tuple = ()  # per member: the deepest indentation it was identified on [m], or None
    certify_sigma: float = CERTIFY_SIGMA  # certify's box: normal and lognormal ranges truncated at this many std

    def __reduce__(self):  # picklable (Dask): the read-only mapping travels as a dict
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields["tissue"] = dict(self.tissue)
        return (_uncertainty, (fields,))

    def as_data(self) -> dict:
        tissue = ({"population": self.population_file} if self.population_file else
                  {"model": self.tissue_model, **{k: v.as_data() for k, v in self.tissue.items()}})
        out = {"tissue": tissue,
               "robot": {"gain": self.gain.as_data(), "velocity_damping": self.velocity_damping.as_data(),
                         "delay_samples": self.delay_samples.as_data()},
               "sensor": {"noise_std": self.noise_std.as_data(), "bias": self.bias.as_data()},
               "reference": {"final": self.final.as_data()}, "samples": self.samples, "seed": self.seed}
        if self.overshoot_n is not None:
            out["overshoot_n"] = self.overshoot_n
        if self.certify_sigma != CERTIFY_SIGMA:  # only when set: older specs keep their hash
            out["certify_sigma"] = self.certify_sigma
        return out


def _uncertainty(fields: dict) -> Uncertainty:
    return Uncertainty(**{**fields, "tissue": MappingProxyType(fields["tissue"])})


@dataclass(frozen=True)
class Spec:
    """A validated spec. ``source`` is the file it came from (for messages only)."""

    name: str
    sample_time: float
    velocity_damping: float
    contact: Contact
    force: float
    poles: tuple[complex, ...]
    observer: Observer
    limits: Limits
    simulation: Simulation
    precision: str
    source: str = field(default="<spec>", compare=False)
    uncertainty: Uncertainty | None = None
    delay_samples: int = 0  # robot.delay_samples: the known loop delay the design is made for
    delay_poles: tuple[complex, ...] = ()  # design.delay_poles: of the delay buffer (default z = 0)
    indentation_max: float | None = None  # operating_point.indentation_max [m]: the law's measured range
    schedule: tuple[float, ...] = ()  # operating_point.schedule [N]: the forces of a gain-scheduled design
    schedule_on: str = "estimate"  # operating_point.schedule_on: estimate (xa0) or reference (r)
    reference_filter: str = "none"  # design.reference_filter: none, or plant_zero (r filtered by the plant's zero)

    def as_mapping(self) -> dict:
        """The spec as a file would hold it: :func:`spec_from_dict` reads it back equal."""
        ob = self.observer
        out = {
            "name": self.name,
            "sample_time": self.sample_time,
            "robot": {"velocity_damping": self.velocity_damping,
                      **({"delay_samples": self.delay_samples} if self.delay_samples else {})},
            "contact": self.contact.as_dict(),
            "operating_point": {"force": self.force,
                                **({"indentation_max": self.indentation_max} if self.indentation_max else {}),
                                **({"schedule": list(self.schedule), "schedule_on": self.schedule_on}
                                   if self.schedule else {})},
            "design": {"poles": [_pole_text(p) for p in self.poles],
                       **({"delay_poles": [_pole_text(p) for p in self.delay_poles]} if self.delay_poles else {}),
                       **({"reference_filter": self.reference_filter} if self.reference_filter != "none" else {})},
            "observer": {"Qx": ob.Qx, "Qp": ob.Qp, "R": ob.R, "gain": ob.gain,
                         **({"P0": ob.P0} if ob.gain == "time_varying" else {}),
                         "initial_state": ob.initial_state},
        }
        lim = {k: v for k, v in (("u_max", self.limits.u_max), ("force_max", self.limits.force_max),
                                 ("force_valid_max", self.limits.force_valid_max)) if v is not None}
        if lim:
            out["limits"] = lim
        sim = self.simulation
        out["simulation"] = {"tissue": sim.tissue.as_dict(), "duration": sim.duration,
                             "reference": {"initial": sim.reference.initial, "final": sim.reference.final,
                                           "step_time": sim.reference.step_time},
                             "noise_std": sim.noise_std, "seed": sim.seed,
                             # the true robot and sensor, written only when they differ from the design's
                             **({"robot_gain": sim.robot_gain} if sim.robot_gain != 1.0 else {}),
                             **({"velocity_damping": sim.velocity_damping} if sim.velocity_damping is not None
                                else {}),
                             **({"delay_samples": sim.delay_samples} if sim.delay_samples else {}),
                             **({"sensor_bias": sim.sensor_bias} if sim.sensor_bias else {})}
        out["codegen"] = {"precision": self.precision}
        if self.uncertainty is not None:
            out["uncertainty"] = self.uncertainty.as_data()
        return out

    def replace(self, **changes) -> "Spec":
        """A new spec with ``changes``, validated as a file would be.

        Keys are the fields of :class:`Spec` (``name``, ``sample_time``,
        ``velocity_damping``, ``contact``, ``force``, ``poles``, ``observer``, ``limits``,
        ``simulation``, ``precision``); nested values may be dataclasses or mappings
        (a mapping for ``observer``, ``limits`` or ``simulation`` updates only the keys it
        names).

        Examples
        --------
        >>> from hcsynth import load_spec
        >>> spec = load_spec("examples/paper-hc-p5.yaml")
        >>> spec.replace(poles=[-8, -8]).poles
        ((-8+0j), (-8+0j))
        >>> spec.replace(sample_time=-1.0)  # doctest: +IGNORE_EXCEPTION_DETAIL
        Traceback (most recent call last):
        hcsynth.errors.SpecError: examples/paper-hc-p5.yaml: sample_time: found -1.0; allowed: a number > 0
        """
        data = self.as_mapping()
        where = {"name": ("name",), "sample_time": ("sample_time",), "velocity_damping": ("robot", "velocity_damping"),
                 "delay_samples": ("robot", "delay_samples"), "delay_poles": ("design", "delay_poles"),
                 "force": ("operating_point", "force"), "poles": ("design", "poles"),
                 "precision": ("codegen", "precision"), "contact": ("contact",), "observer": ("observer",),
                 "limits": ("limits",), "simulation": ("simulation",), "uncertainty": ("uncertainty",),
                 "schedule": ("operating_point", "schedule"), "reference_filter": ("design", "reference_filter")}
        for key, value in changes.items():
            if key not in where:
                raise SpecError(self.source, key, "an unknown field of Spec", ", ".join(where))
            path = where[key]
            value = _plain(value)
            if key in ("poles", "delay_poles") and isinstance(value, (list, tuple)):
                try:
                    value = [_pole_text(complex(p)) for p in value]
                except (TypeError, ValueError):
                    pass  # the parser names the field and what it found
            if key == "uncertainty" and value is None:
                data.pop("uncertainty", None)
                continue
            if key == "schedule" and not value:  # the plain controller at one force
                data["operating_point"].pop("schedule", None)
                data["operating_point"].pop("schedule_on", None)
                continue
            if key in ("observer", "limits", "simulation", "uncertainty") and isinstance(value, dict):
                base = dict(data.get(key, {}))
                if key == "observer" and value.get("gain") == "steady_state":
                    base.pop("P0", None)
                base.update(value)
                value = base
            node = data
            for part in path[:-1]:
                node = node.setdefault(part, {})
            node[path[-1]] = value
        return _Parser(self.source).spec(data)

    def canonical(self) -> dict:
        """The parsed spec with defaults filled in, as plain JSON-able data (what the hash
        covers). ``observer.initial_state`` is left out at its default, so that specs older
        than it keep their hash."""
        d = self.as_mapping()
        ob = d["observer"]
        ob["P0"] = self.observer.P0
        if ob["initial_state"] == "zero":
            del ob["initial_state"]
        d["limits"] = {"u_max": self.limits.u_max, "force_max": self.limits.force_max}
        if self.limits.force_valid_max is not None:  # only when set: older specs keep their hash
            d["limits"]["force_valid_max"] = self.limits.force_valid_max
        return d

    def sha256(self) -> str:
        """SHA-256 of the canonical parsed spec (independent of YAML formatting)."""
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def generation_sha256(self) -> str:
        """SHA-256 of exactly what determines the generated files: the canonical spec without
        its analysis-only sections (:data:`ANALYSIS_SECTIONS`: simulation, uncertainty; a
        population file is read by the analysis only). The banners and ``<PREFIX>_SPEC_SHA256``
        carry it, and ``hcsynth check`` compares it."""
        d = {k: v for k, v in self.canonical().items() if k not in ANALYSIS_SECTIONS}
        text = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


ANALYSIS_SECTIONS = ("simulation", "uncertainty")  # read by simulate/robustness, never by generate


def _plain(value):
    """Dataclasses and mappings as plain dicts (for Spec.replace)."""
    if isinstance(value, Contact):
        return value.as_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if v is not None:
                out[f.name] = _plain(v)
        return out
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if type(value).__module__ == "numpy":  # numpy scalars and arrays as the plain numbers a file holds
        return _plain(value.tolist())
    return value


def _pole_text(p: complex) -> float | str:
    if p.imag == 0:
        return p.real
    return f"{p.real!r}{p.imag:+}j"


# ---------------------------------------------------------------------------------
# loading


def load_spec(path: str | os.PathLike) -> Spec:
    """Read and validate a spec file.

    Parameters
    ----------
    path : str or os.PathLike
        A YAML spec (docs/spec.md).

    Returns
    -------
    Spec

    Raises
    ------
    SpecError
        For anything from an unreadable file to a value out of range; the message
        names the file, the field, what was found and what is allowed.

    Examples
    --------
    >>> from hcsynth import load_spec
    >>> spec = load_spec("examples/paper-hc-p5.yaml")
    >>> spec.name, spec.contact.model, spec.poles
    ('paper_hc_p5', 'hunt_crossley', ((-5+0j), (-5+0j)))
    """
    src = str(path)
    if os.path.isdir(src):
        raise SpecError(src, "<file>", "a directory", "a YAML spec file")
    try:
        with open(src, encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise SpecError(src, "<file>", "no such file", "an existing YAML spec file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(src, "<file>", f"unreadable ({e.__class__.__name__})", "a UTF-8 YAML file") from None
    return parse_spec(text, source=src)


def parse_spec(text: str, source: str = "<spec>") -> Spec:
    """Validate spec text (YAML with YAML 1.2 numbers, no duplicate keys, no object tags:
    :mod:`hcsynth.yamlio`); ``source`` names it in errors.

    Examples
    --------
    >>> from hcsynth import parse_spec
    >>> parse_spec("name: x")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    hcsynth.errors.SpecError: <spec>: sample_time: found nothing (missing); allowed: a value: ...
    """
    try:
        data = yamlio.load(text)
    except yamlio.DuplicateKeyError as e:
        raise SpecError(source, str(e.key), f"the key twice (lines {e.first} and {e.second})",
                        "each key once") from None
    except RecursionError:
        raise SpecError(source, "<yaml>", "nesting too deep", "a spec of plain mappings and lists") from None
    except yaml.constructor.ConstructorError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "?"
        raise SpecError(source, "<yaml>", f"a YAML tag that would construct an object at {where}",
                        "plain YAML: mappings, lists, numbers and strings") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "?"
        problem = getattr(e, "problem", None) or e.__class__.__name__
        raise SpecError(source, "<yaml>", f"invalid YAML at {where} ({problem})", "a YAML mapping") from None
    if data is None:
        raise SpecError(source, "<file>", "an empty file", "a YAML mapping with the spec keys")
    return _Parser(source).spec(data)


def spec_from_dict(mapping: Mapping, source: str = "<dict>") -> Spec:
    """Validate a spec given as a mapping (the same keys and messages as a file).

    Examples
    --------
    >>> from hcsynth import spec_from_dict
    >>> spec = spec_from_dict({"name": "hc_p5", "sample_time": 0.001,
    ...     "robot": {"velocity_damping": 0.05},
    ...     "contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23},
    ...     "operating_point": {"force": 5.0}, "design": {"poles": [-5.0, -5.0]},
    ...     "observer": {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005}})
    >>> spec.force
    5.0
    """
    return _Parser(source).spec(_plain(dict(mapping)) if isinstance(mapping, Mapping) else mapping)


def parse_contact(mapping: Any, field: str = "contact", source: str = "<arguments>") -> Contact:
    """Validate a ``contact:``-style mapping (model and its parameters)."""
    return _Parser(source).contact(mapping, field)


class _Parser:
    def __init__(self, source: str):
        self.src = source

    def fail(self, fld: str, found: Any, allowed: str) -> SpecError:
        return SpecError(self.src, fld, found if isinstance(found, str) and found.startswith("<") else _show(found), allowed)

    def mapping(self, value: Any, fld: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
        if not isinstance(value, dict):
            raise self.fail(fld or "<top>", value, "a mapping")
        for k in value:
            if not isinstance(k, str) or k not in required + optional:
                keys = ", ".join(required + optional)
                near = difflib.get_close_matches(str(k), required + optional, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                raise SpecError(self.src, _join(fld, str(k)), "an unknown key" + hint, f"the keys {keys}")
        for k in required:
            if k not in value:
                raise SpecError(self.src, _join(fld, k), "nothing (missing)", "a value: this key is required")
        return value

    def schedule(self, value: Any, force: float) -> tuple[float, ...]:
        """operating_point.schedule: forces [N], increasing, all > 0, covering the operating force."""
        fld = "operating_point.schedule"
        if value is None:
            return ()
        if not isinstance(value, list) or not 2 <= len(value) <= MAX_SCHEDULE_POINTS:
            raise self.fail(fld, value if not isinstance(value, list) else f"<a list of {len(value)} forces>",
                            f"a list of 2 to {MAX_SCHEDULE_POINTS} forces [N]")
        out = tuple(self.number(v, f"{fld}[{i}]", positive=True) for i, v in enumerate(value))
        for i in range(1, len(out)):
            if not out[i] > out[i - 1]:
                raise SpecError(self.src, f"{fld}[{i}]", f"{out[i]!r} after {out[i - 1]!r}",
                                "strictly increasing forces (no repeats)")
        if not out[0] <= force <= out[-1]:
            raise SpecError(self.src, fld, f"{out[0]:g} to {out[-1]:g} N",
                            f"a range covering operating_point.force = {force:g} N")
        return out

    def section(self, value: Any, fld: str) -> dict:
        """A fixed section of the spec: its keys from KEYS."""
        return self.mapping(value, fld, *KEYS[fld])

    def number(self, value: Any, fld: str, *, positive: bool = False, nonneg: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(fld, value, "a number")
        try:
            v = float(value)
        except OverflowError:  # an integer beyond the double range (YAML ints are unbounded)
            raise self.fail(fld, f"<an integer of {len(str(abs(value)))} digits>", "a finite number") from None
        if not math.isfinite(v):
            raise self.fail(fld, value, "a finite number")
        if positive and not v > 0:
            raise self.fail(fld, value, "a number > 0")
        if nonneg and not v >= 0:
            raise self.fail(fld, value, "a number >= 0")
        return v

    def choice(self, value: Any, fld: str, allowed: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in allowed:
            raise self.fail(fld, value, " | ".join(allowed))
        return value

    def name(self, name: Any, fld: str = "name") -> str:
        """The C prefix every generated symbol carries."""
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise self.fail(fld, name, "a C identifier prefix matching ^[a-z][a-z0-9_]{0,30}$")
        if name.endswith(RESERVED_SUFFIXES):
            raise self.fail(fld, name, "a prefix not ending in " + ", ".join(RESERVED_SUFFIXES)
                            + " (its symbols would collide with another controller's: x_active_state)")
        return name

    def spec(self, data: Any) -> Spec:
        d = self.section(data, "")
        name = self.name(d["name"])
        ts = self.number(d["sample_time"], "sample_time", positive=True)
        if not MIN_SAMPLE_TIME <= ts <= 1.0:  # below 1 ns no force loop runs, and 1/Ts must stay finite
            raise self.fail("sample_time", d["sample_time"], f"a sample time in seconds, {MIN_SAMPLE_TIME:g} <= Ts <= 1")
        robot = self.section(d["robot"], "robot")
        kv = self.number(robot["velocity_damping"], "robot.velocity_damping", nonneg=True)
        delay = self.delay(robot.get("delay_samples", 0), "robot.delay_samples", ts, most=MAX_DESIGN_DELAY_SAMPLES)
        contact = self.contact(d["contact"], "contact")
        if not contact.law.designable:
            raise DesignError(self.src, "contact.model", contact.law.refusal)
        op = self.section(d["operating_point"], "operating_point")
        force = self.number(op["force"], "operating_point.force", positive=True)
        depth = (self.number(op["indentation_max"], "operating_point.indentation_max", positive=True)
                 if "indentation_max" in op else None)
        schedule = self.schedule(op.get("schedule"), force)
        schedule_on = self.choice(op.get("schedule_on", "estimate"), "operating_point.schedule_on", SCHEDULE_ON)
        if "schedule_on" in op and not schedule:
            raise SpecError(self.src, "operating_point.schedule_on", repr(op["schedule_on"]),
                            "schedule_on only with operating_point.schedule")
        design = self.section(d["design"], "design")
        poles = self.poles(design["poles"], "design.poles", contact.model)
        delay_poles = ()
        if "delay_poles" in design:
            delay_poles = self.poles(design["delay_poles"], "design.delay_poles", None)
            if len(delay_poles) != delay:
                raise SpecError(self.src, "design.delay_poles", f"{len(delay_poles)} poles",
                                f"exactly robot.delay_samples = {delay}, one per buffer state")
        reference_filter = self.choice(design.get("reference_filter", "none"), "design.reference_filter",
                                       REFERENCE_FILTERS)
        observer = self.observer(d["observer"])
        limits = self.limits(d.get("limits"))
        if limits.force_valid_max is not None and not limits.force_valid_max > force:
            raise self.fail("limits.force_valid_max", d["limits"]["force_valid_max"],
                            f"a bound above operating_point.force ({force:g} N): the force sought must be plausible")
        simulation = self.simulation(d.get("simulation"), contact, force, delay, ts)
        cg = self.section(d.get("codegen", {}) or {}, "codegen")
        precision = self.choice(cg.get("precision", "double"), "codegen.precision", PRECISIONS)
        uncertainty = self.uncertainty(d["uncertainty"], simulation, kv, ts) if "uncertainty" in d else None
        return Spec(name=name, sample_time=ts, velocity_damping=kv, contact=contact, force=force,
                    poles=poles, observer=observer, limits=limits, simulation=simulation,
                    precision=precision, source=self.src, uncertainty=uncertainty, delay_samples=delay,
                    delay_poles=delay_poles, indentation_max=depth, schedule=schedule, schedule_on=schedule_on,
                    reference_filter=reference_filter)

    def contact(self, value: Any, fld: str) -> Contact:
        if not isinstance(value, dict) or "model" not in value:
            if isinstance(value, dict):
                raise SpecError(self.src, _join(fld, "model"), "nothing (missing)", " | ".join(MODEL_PARAMETERS))
            raise self.fail(fld, value, "a mapping with model and its parameters")
        model = self.choice(value["model"], _join(fld, "model"), tuple(MODEL_PARAMETERS))
        names = MODEL_PARAMETERS[model]
        law = LAWS[model]
        optional = ("damping_exponent",) if law.variants else ()
        self.mapping(value, fld, ("model",) + names, optional)
        params = {k: self.number(value[k], _join(fld, k), positive=True) for k in names}
        for k in law.exponents:
            if not EXPONENT_RANGE[0] <= params[k] <= EXPONENT_RANGE[1]:
                raise self.fail(_join(fld, k), value[k], f"an exponent from {EXPONENT_RANGE[0]:g} to "
                                f"{EXPONENT_RANGE[1]:g} (measured soft tissue: about 1 to 3.5)")
        if not law.variants:
            return Contact(model=model, params=MappingProxyType(params))
        de = self.choice(value.get("damping_exponent", law.variants[0]), _join(fld, "damping_exponent"), law.variants)
        return Contact(model=model, params=MappingProxyType(params), damping_exponent=de)

    def poles(self, value: Any, fld: str, model: str) -> tuple[complex, ...]:
        if not isinstance(value, list):
            raise self.fail(fld, value, "a list of continuous-time poles [rad/s]")
        poles = []
        for i, p in enumerate(value):
            f = f"{fld}[{i}]"
            if isinstance(p, str) and _COMPLEX.match(p):
                c = complex(p.replace(" ", ""))
            elif isinstance(p, str):
                raise self.fail(f, p, "a real number or a complex one written like -5+2j")
            else:
                c = complex(self.number(p, f))
            if not (math.isfinite(c.real) and math.isfinite(c.imag)):
                raise self.fail(f, p, "a finite pole")
            if not c.real < 0:
                raise self.fail(f, p, "a stable pole: real part < 0")
            poles.append(c)
        law = LAWS.get(model)
        n = law.plant_order if law is not None and law.designable else None
        if n is not None and len(poles) != n:
            raise SpecError(self.src, fld, f"{len(poles)} poles", f"exactly {n}, one per state of the {model} plant")
        rest = sorted((p for p in poles if p.imag != 0), key=lambda c: (c.real, abs(c.imag), c.imag))
        for a, b in zip(rest[::2], rest[1::2]):
            if a != b.conjugate():
                break
        else:
            if len(rest) % 2 == 0:
                return tuple(poles)
        raise SpecError(self.src, fld, "complex poles without their conjugates", "complex poles in conjugate pairs")

    def observer(self, value: Any) -> Observer:
        o = self.section(value, "observer")
        gain = self.choice(o.get("gain", "steady_state"), "observer.gain", GAINS)
        if "P0" in o and gain != "time_varying":
            raise SpecError(self.src, "observer.P0", "P0 with gain: steady_state", "P0 only with gain: time_varying")
        return Observer(Qx=self.number(o["Qx"], "observer.Qx", positive=True),
                        Qp=self.number(o["Qp"], "observer.Qp", positive=True),
                        R=self.number(o["R"], "observer.R", positive=True),
                        gain=gain, P0=self.number(o.get("P0", 1.0), "observer.P0", positive=True),
                        initial_state=self.choice(o.get("initial_state", "zero"), "observer.initial_state",
                                                  INITIAL_STATES))

    def limits(self, value: Any) -> Limits:
        if value is None:
            return Limits()
        lim = self.section(value, "limits")
        out = Limits(
            u_max=self.number(lim["u_max"], "limits.u_max", positive=True) if "u_max" in lim else None,
            force_max=self.number(lim["force_max"], "limits.force_max", positive=True) if "force_max" in lim else None,
            force_valid_max=(self.number(lim["force_valid_max"], "limits.force_valid_max", positive=True)
                             if "force_valid_max" in lim else None))
        if out.force_valid_max is not None and out.force_max is not None and not out.force_valid_max > out.force_max:
            raise self.fail("limits.force_valid_max", lim["force_valid_max"],
                            f"a bound above limits.force_max ({out.force_max:g} N): samples between them must "
                            "still reach FORCE_LIMIT")
        return out

    def simulation(self, value: Any, contact: Contact, force: float, robot_delay: int = 0,
                   ts: float | None = None) -> Simulation:
        s = self.section({} if value is None else value, "simulation")
        tissue = self.contact(s["tissue"], "simulation.tissue") if "tissue" in s else contact
        if not tissue.law.designable:
            raise SpecError(self.src, "simulation.tissue.model", tissue.model,
                            "a law with a static equilibrium (Maxwell cannot hold the initial force)")
        duration = self.number(s.get("duration", 6.0), "simulation.duration", positive=True)
        ref = self.section(s.get("reference", {}) or {}, "simulation.reference")
        reference = Reference(
            initial=self.number(ref.get("initial", 0.1 * force), "simulation.reference.initial", positive=True),
            final=self.number(ref.get("final", force), "simulation.reference.final", positive=True),
            step_time=self.number(ref.get("step_time", 0.5), "simulation.reference.step_time", nonneg=True))
        if ts is not None and not (math.isfinite(duration / ts) and 2 <= round(duration / ts) <= MAX_SIMULATION_SAMPLES):
            raise self.fail("simulation.duration", s.get("duration", 6.0),
                            f"a duration of 2 to {MAX_SIMULATION_SAMPLES} samples of sample_time {ts:g} s "
                            f"(found {duration / ts:.3g} samples)")
        if reference.step_time >= duration:
            raise self.fail("simulation.reference.step_time", ref.get("step_time", 0.5),
                            f"a time before the end of the run (duration {duration:g} s)")
        noise = self.number(s.get("noise_std", 0.0), "simulation.noise_std", nonneg=True)
        seed = s.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise self.fail("simulation.seed", seed, "an integer from 0 to 2^63 - 1")
        gain = self.number(s.get("robot_gain", 1.0), "simulation.robot_gain", positive=True)
        if not ROBOT_GAIN_RANGE[0] <= gain <= ROBOT_GAIN_RANGE[1]:
            raise self.fail("simulation.robot_gain", s.get("robot_gain"), f"a gain from {ROBOT_GAIN_RANGE[0]:g} to "
                            f"{ROBOT_GAIN_RANGE[1]:g} (the robot's true U-to-acceleration factor; 1 is nominal)")
        kv = (self.number(s["velocity_damping"], "simulation.velocity_damping", nonneg=True)
              if "velocity_damping" in s else None)
        delay = self.delay(s.get("delay_samples", robot_delay), "simulation.delay_samples", ts)
        bias = self.number(s.get("sensor_bias", 0.0), "simulation.sensor_bias")
        return Simulation(tissue=tissue, duration=duration, reference=reference, noise_std=noise, seed=seed,
                          robot_gain=gain, velocity_damping=kv, delay_samples=delay, sensor_bias=bias)

    def delay(self, value: Any, fld: str, ts: float | None = None, most: int = MAX_DELAY_SAMPLES) -> int:
        """A delay in samples: an integer >= 0, at most ``most`` and 1 s of samples."""
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise self.fail(fld, value, "an integer number of samples >= 0")
        limit = most if ts is None else min(most, int(1.0 / ts))
        if value > limit:
            why = ("a delay-aware design places a pole and estimates a state per sample of delay: beyond "
                   f"{most} it is numerically unreliable and slow" if most == MAX_DESIGN_DELAY_SAMPLES else
                   "the linear analysis of a loop with a longer delay is too large to be quick")
            raise self.fail(fld, value, f"at most {limit} samples (1 s of samples, and at most {most}: {why})")
        return value

    def dist(self, value: Any, fld: str, *, positive: bool = False, nonneg: bool = False,
             integer: bool = False, within: tuple[float, float] | None = None, ts: float | None = None) -> Dist:
        """A number or a distribution {dist: normal|lognormal|uniform|choice, ...} whose draws
        (normal and lognormal: within 6 standard deviations) lie within ``within``."""
        d = self._dist(value, fld, positive=positive, nonneg=nonneg, integer=integer, ts=ts)
        if within is not None:
            lo, hi = d.support()
            if not (within[0] <= lo and hi <= within[1]):
                raise SpecError(self.src, fld, f"{lo:.4g}" if d.kind == "fixed" else f"{d.kind} drawing from {lo:.4g} to {hi:.4g}",
                                f"draws within {within[0]:g} to {within[1]:g} (the field's range)")
        return d

    def _dist(self, value: Any, fld: str, *, positive: bool, nonneg: bool, integer: bool,
              ts: float | None) -> Dist:
        if not isinstance(value, dict):
            if integer:
                return Dist("fixed", self.delay(value, fld, ts))
            return Dist("fixed", self.number(value, fld, positive=positive, nonneg=nonneg))
        kind = self.choice(value.get("dist"), _join(fld, "dist"), distribution_names())
        if integer and kind != "choice":
            raise SpecError(self.src, _join(fld, "dist"), repr(kind), "choice (a delay is a whole number of samples)")
        if kind == "choice":
            self.mapping(value, fld, ("dist", "values"))
            vals = value["values"]
            if not isinstance(vals, list) or not vals or len(vals) > 10000:
                raise self.fail(_join(fld, "values"), vals, "a list of 1 to 10000 values")
            conv = (lambda v, i: self.delay(v, f"{fld}.values[{i}]", ts)) if integer else \
                (lambda v, i: self.number(v, f"{fld}.values[{i}]", positive=positive, nonneg=nonneg))
            return Dist("choice", values=tuple(conv(v, i) for i, v in enumerate(vals)))
        family = FAMILIES[kind]
        a_key, b_key = family.keys
        self.mapping(value, fld, ("dist", a_key, b_key))
        a = self.number(value[a_key], _join(fld, a_key))
        b = self.number(value[b_key], _join(fld, b_key))
        wrong = family.problem(a, b, "positive" if positive else "nonneg" if nonneg else "")
        if wrong is not None:
            key, allowed = wrong
            if key is None:
                raise SpecError(self.src, fld, f"{kind} with {a_key} {a!r} and {b_key} {b!r}", allowed)
            raise self.fail(_join(fld, key), value[key], allowed)
        return Dist(kind, a, b)

    def uncertainty(self, value: Any, sim: Simulation, kv: float, ts: float) -> Uncertainty:
        u = self.section(value, "uncertainty")
        t = u.get("tissue") or {}
        if not isinstance(t, dict):
            raise self.fail("uncertainty.tissue", t, "a mapping: model and parameters, or population: FILE")
        population, pfile, depth = (), None, ()
        if "population" in t:
            self.mapping(t, "uncertainty.tissue", ("population",))
            pfile = t["population"]
            population, depth = self.population(pfile, "uncertainty.tissue.population")
            model, tissue = population[0].model, {}
        else:
            model = self.choice(t.get("model", sim.tissue.model), "uncertainty.tissue.model",
                                tuple(k for k, v in LAWS.items() if v.designable))
            names = MODEL_PARAMETERS[model]
            self.mapping(t, "uncertainty.tissue", () if model == sim.tissue.model else names, ("model",) + names)
            tissue = {k: (self.dist(t[k], f"uncertainty.tissue.{k}", positive=True,
                                    within=EXPONENT_RANGE if k in LAWS[model].exponents else None) if k in t
                          else Dist("fixed", float(sim.tissue.params[k]))) for k in names}
        r = self.section(u.get("robot") or {}, "uncertainty.robot")
        sn = self.section(u.get("sensor") or {}, "uncertainty.sensor")
        ref = self.section(u.get("reference") or {}, "uncertainty.reference")
        samples = u.get("samples", 1000)
        if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_SAMPLES:
            raise self.fail("uncertainty.samples", samples, f"an integer from 1 to {MAX_SAMPLES}")
        seed = u.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise self.fail("uncertainty.seed", seed, "an integer from 0 to 2^63 - 1")
        over = self.number(u["overshoot_n"], "uncertainty.overshoot_n", positive=True) if "overshoot_n" in u \
            else None
        csig = self.number(u.get("certify_sigma", CERTIFY_SIGMA), "uncertainty.certify_sigma", positive=True)
        if not csig <= SIGMAS:
            raise self.fail("uncertainty.certify_sigma", u["certify_sigma"],
                            f"a number of standard deviations > 0 and at most {SIGMAS:g} (the draws' own range)")
        return Uncertainty(
            tissue_model=model, tissue=MappingProxyType(tissue), population=population, population_file=pfile,
            gain=self.dist(r.get("gain", sim.robot_gain), "uncertainty.robot.gain", positive=True,
                           within=ROBOT_GAIN_RANGE),
            velocity_damping=self.dist(r.get("velocity_damping", sim.true_velocity_damping(kv)),
                                       "uncertainty.robot.velocity_damping", nonneg=True),
            delay_samples=self.dist(r.get("delay_samples", sim.delay_samples), "uncertainty.robot.delay_samples", ts=ts,
                                    integer=True),
            noise_std=self.dist(sn.get("noise_std", sim.noise_std), "uncertainty.sensor.noise_std", nonneg=True),
            bias=self.dist(sn.get("bias", sim.sensor_bias), "uncertainty.sensor.bias"),
            final=self.dist(ref.get("final", sim.reference.final), "uncertainty.reference.final", positive=True),
            overshoot_n=over, samples=samples, seed=seed, population_depth=depth, certify_sigma=csig)

    def population(self, value: Any, fld: str) -> tuple[tuple[Contact, ...], tuple]:
        """A YAML list of contact-style blocks (a file beside the spec, or an absolute path), and
        each entry's ``indentation_max_m`` (the deepest indentation it was identified on; None
        where not given)."""
        if not isinstance(value, str) or not value:
            raise self.fail(fld, value, "the path of a YAML file listing contact blocks")
        base = os.path.dirname(self.src) if not self.src.startswith("<") else "."
        path = value if os.path.isabs(value) else os.path.join(base, value)
        try:
            if os.path.isdir(path):
                raise SpecError(self.src, fld, f"{value!r}: a folder", "a YAML file of contact blocks")
            if os.path.exists(path) and not os.path.isfile(path):
                raise SpecError(self.src, fld, f"{value!r}: not a regular file", "a YAML file of contact blocks")
            if not os.path.isfile(path):
                raise FileNotFoundError
            if os.path.getsize(path) > 64 * 2**20:
                raise SpecError(self.src, fld, f"{value!r}, larger than 64 MiB", "a population file up to 64 MiB")
            with open(path, encoding="utf-8") as f:
                data = yamlio.load(f)
        except FileNotFoundError:
            raise SpecError(self.src, fld, f"{value!r}: no such file", "an existing YAML file of contact blocks") \
                from None
        except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError) as e:
            raise SpecError(self.src, fld, f"{value!r}: unreadable ({e.__class__.__name__})",
                            "a YAML list of contact blocks") from None
        if not isinstance(data, list) or not data:
            raise SpecError(self.src, fld, f"{value!r} holding {type(data).__name__}",
                            "a non-empty YAML list of contact blocks")
        out, depths = [], []
        for i, entry in enumerate(data):
            where = f"{fld}[{i}]"
            depth = None
            if isinstance(entry, dict) and "contact" in entry:
                if "indentation_max_m" in entry:
                    depth = self.number(entry["indentation_max_m"], f"{where}.indentation_max_m", positive=True)
                entry = entry["contact"]
            c = _Parser(path).contact(entry, where) if isinstance(entry, dict) else None
            if c is None:
                raise SpecError(self.src, where, _show(entry), "a contact block (model and parameters)")
            if not c.law.designable:
                raise SpecError(self.src, f"{where}.model", c.model, "a law with a static equilibrium")
            out.append(c)
            depths.append(depth)
        return tuple(out), tuple(depths)


def check_name(name: Any, source: str = "<arguments>", field: str = "--name") -> str:
    """``name`` if it can be a spec's name (the C prefix), else SpecError naming ``field``."""
    return _Parser(source).name(name, field)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _show(value: Any) -> str:
    if value is None:
        return "nothing (an empty value)"
    if hasattr(value, "item") and not isinstance(value, (dict, list)):  # a numpy scalar: its plain value
        value = value.item()
    text = repr(value) if not isinstance(value, (dict, list)) else ("a mapping" if isinstance(value, dict) else "a list")
    text = text.replace("\n", " ")
    return text if len(text) <= 60 else text[:57] + "..."
