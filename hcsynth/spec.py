"""Spec loading: YAML in, a validated, immutable :class:`Spec` out.

Every value is typed and range-checked here, so that no later stage sees a value
the user did not mean. Unknown keys are errors, because a typo must never be silently
ignored. A spec comes from a file (:func:`load_spec`), from text (:func:`parse_spec`) or
from a mapping (:func:`spec_from_dict`); all three validate the same way, and so does
:meth:`Spec.replace`.

The spec is described once: every YAML key is a field of one of the frozen dataclasses
below, and its :class:`Key` (the field's metadata: where it sits in the YAML, its kind,
unit, range, default, when it is written, what the docs say of it) drives the parser,
the canonical dump (:meth:`Spec.as_mapping`, :meth:`Spec.canonical`), :meth:`Spec.replace`,
the JSON Schema (:mod:`hcsynth.schema`) and the key tables of docs/spec.md
(:func:`key_table`, printed by ``hcsynth schema --markdown``). What needs more than one key
(a schedule covering the operating force, one delay pole per sample of delay) is a named
check of the parser, run right after its key.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Mapping

import yaml

from . import yamlio
from .distributions import FAMILIES, SIGMAS, names as distribution_names
from .errors import DesignError, SpecError
from .physics.laws import EXPONENT_RANGE, LAWS, MODEL_PARAMETERS, Contact
from .physics.surface import STILL, Surface, Wave

NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_]{0,30}$")
#: name endings that would make two controllers' symbols collide (x_active_state is both x's
#: function and x_active's type)
RESERVED_SUFFIXES = ("_active",)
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
MAX_SEED = 2**63 - 1

_COMPLEX = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*[-+]\s*(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?j\s*$")


# ---------------------------------------------------------------------------------
# the description of a key


class _Sentinel:
    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Sentinel("REQUIRED")  # the key must be given
EMPTY = _Sentinel("EMPTY")  # a section: absent or null reads as an empty mapping


@dataclass(frozen=True)
class Derived:
    """A default read off keys parsed before it: ``of(values)``, where ``values`` maps each
    earlier key's dotted path (``operating_point.force``) to its parsed value; ``doc`` is
    what docs/spec.md says of it. It is validated like a value given."""

    of: Callable[[Mapping[str, Any]], Any]
    doc: str


@dataclass(frozen=True)
class Key:
    """One YAML key: the metadata of the dataclass field that holds it.

    ``path`` is where it sits below its section (``("operating_point", "force")`` on
    :class:`Spec`); ``kind`` names how it is read (``_Parser.kind_<kind>``), written
    (:func:`_to_data`) and typed in the JSON Schema (``hcsynth.schema``). ``dump`` says when
    :meth:`Spec.as_mapping` writes it (``always``; ``set``: not None and not empty;
    ``nondefault``: not equal to its default), ``hash`` the same for :meth:`Spec.canonical`
    when it differs (older specs keep their hash); ``only_with`` = (sibling field, value)
    allows the key only when the sibling has that value (None: is set), and it is written
    only then; ``check`` names a ``_Parser.check_<check>`` run after it is read."""

    path: tuple[str, ...]
    kind: str
    unit: str = "–"
    doc: str = ""
    default: Any = REQUIRED
    default_doc: str | None = None
    sign: str = ""  # positive | nonneg | "" (numbers and distributions)
    low: float | None = None  # a number's or an integer's range, and what the refusal says
    high: float | None = None
    refuse: str = ""
    choices: tuple = ()
    most: int = MAX_DELAY_SAMPLES  # delay: the largest number of samples
    per_state: bool = False  # poles: exactly one per state of the contact law's plant
    section: type | None = None  # section: the dataclass of the mapping
    integer: bool = False  # dist: a whole number of samples (a delay)
    within: tuple[float, float] | None = None  # dist: where every draw must lie
    dump: str = "always"
    hash: str | None = None
    only_with: tuple[str, Any] | None = None
    check: str | None = None
    rows: Callable[[], tuple] | None = None  # docs rows of a composite key: (suffix, unit, doc, default)
    schema: str = ""  # the JSON Schema's short description (default: the unit)


def key(path: str, kind: str, *, init: Any = dataclasses.MISSING, **meta) -> Any:
    """A dataclass field holding the YAML key at ``path`` (dotted, below its section);
    ``init`` is the field's Python default (needed for the fields after it), the YAML default
    is ``default``."""
    return field(default=init, metadata={"key": Key(tuple(path.split(".")), kind, **meta)})


@functools.cache
def keys_of(cls: type) -> dict[str, Key]:
    """Field name -> Key, in field order, of a spec dataclass (once per class; not to be mutated)."""
    return {f.name: f.metadata["key"] for f in dataclasses.fields(cls) if "key" in f.metadata}


@functools.cache
def tree_of(cls: type) -> dict:
    """The YAML shape of a section: key -> field name (a leaf) or a sub-mapping, in the order
    the keys first appear among the fields (the order they are read, written and listed; once
    per class, not to be mutated)."""
    tree: dict = {}
    for name, k in keys_of(cls).items():
        node = tree
        for part in k.path[:-1]:
            node = node.setdefault(part, {})
        node[k.path[-1]] = name
    return tree


def is_required(cls: type, node) -> bool:
    """Whether the YAML node (a field name of ``cls``, or a sub-mapping of its tree) must be given."""
    if isinstance(node, dict):
        return any(is_required(cls, v) for v in node.values())
    return keys_of(cls)[node].default is REQUIRED


def _allowed(k: Key, sibling_value) -> bool:
    """Whether ``k``'s only_with condition holds for its sibling's value (want None: is set)."""
    want = k.only_with[1]
    return bool(sibling_value) if want is None else sibling_value == want


def walk(cls: type, prefix: str = "", tree: dict | None = None):
    """Every (dotted path, Key, owning class) below ``cls``, sections included, in the YAML's
    order (:func:`tree_of`)."""
    ks = keys_of(cls)
    for yaml_key, node in (tree_of(cls) if tree is None else tree).items():
        path = _join(prefix, yaml_key)
        if isinstance(node, dict):
            yield from walk(cls, path, node)
            continue
        yield path, ks[node], cls
        if ks[node].kind == "section":
            yield from walk(ks[node].section, path)


def _sections(cls: type, prefix: str, tree: dict, out: dict) -> None:
    out[prefix] = (tuple(k for k, v in tree.items() if is_required(cls, v)),
                   tuple(k for k, v in tree.items() if not is_required(cls, v)))
    for yaml_key, node in tree.items():
        path = _join(prefix, yaml_key)
        if isinstance(node, dict):
            _sections(cls, path, node, out)
        elif keys_of(cls)[node].kind == "section":
            sub = keys_of(cls)[node].section
            _sections(sub, path, tree_of(sub), out)


# ---------------------------------------------------------------------------------
# the sections


@dataclass(frozen=True)
class Observer:
    Qx: float = key("Qx", "number", sign="positive", doc="process covariance of the plant states, `> 0`")
    Qp: float = key("Qp", "number", sign="positive", doc="process covariance of the active state, `> 0`")
    R: float = key("R", "number", sign="positive", unit="N²", doc="measurement covariance, `> 0`")
    gain: str = key("gain", "choice", init="steady_state", default="steady_state", choices=GAINS,
                    doc="`steady_state` (DARE) or `time_varying` (eq. 35 in the controller)")
    P0: float = key("P0", "number", init=1.0, default=1.0, sign="positive", only_with=("gain", "time_varying"),
                    hash="always", doc="`time_varying` only: `P(0) = P0 I`, `> 0`", schema="only with gain: time_varying")
    initial_state: str = key("initial_state", "choice", init="zero", default="zero", choices=INITIAL_STATES,
                             hash="nondefault",
                             doc="`zero` (`xa(0) = [y0, 0, ..., 0]`) or `rest` (the plant at rest at y0; "
                                 "docs/method.md)")  # canonical: left out at its default, older specs keep their hash


@dataclass(frozen=True)
class Limits:
    u_max: float | None = key("u_max", "number", init=None, default=None, sign="positive", unit="m/s²",
                              dump="set", hash="always",
                              doc="`|U|` bound, `> 0`; absent: no saturation (generate warns)")
    force_max: float | None = key("force_max", "number", init=None, default=None, sign="positive", unit="N",
                                  dump="set", hash="always",
                                  doc="a measured force above it sets `FORCE_LIMIT`, `> 0`; absent: no force fault")
    force_valid_max: float | None = key(
        "force_valid_max", "number", init=None, default=None, sign="positive", unit="N", dump="set",
        check="above_force_max", schema="sensor plausibility bound [N]",
        doc="sensor plausibility bound: a sample with \\|y\\| above it is ignored (state kept, last command "
            "returned) and sets `IMPLAUSIBLE_INPUT`; must exceed `force_max` and `operating_point.force`; "
            "absent: no bound")


@dataclass(frozen=True)
class Reference:
    initial: float = key("initial", "number", sign="positive", unit="N",
                         default=Derived(lambda v: 0.1 * v["operating_point.force"], "`0.1 F_d`"),
                         doc="`> 0` (the tissue starts at rest at this force)")
    final: float = key("final", "number", sign="positive", unit="N",
                       default=Derived(lambda v: v["operating_point.force"], "`F_d`"), doc="`> 0`")
    step_time: float = key("step_time", "number", default=0.5, sign="nonneg", unit="s",
                           doc="`>= 0`, before the end of the run")


def _designed(path: str, doc: str) -> Derived:
    return Derived(lambda v: v[path], doc)


STARTS = ("contact", "free")
MAX_WAVES = 64  # sinusoids of simulation.surface.motion
SURFACE_FILE_MAX_BYTES = 64 * 2**20
FREE_START_LAWS = ("hunt_crossley", "elastic", "kelvin_voigt")  # the algebraic laws: out of contact a lag law's
# force state would keep following the axis


def _surface_rows():
    return (("motion", "–", "a list of sinusoids `{amplitude: m, frequency: Hz, phase: rad}` of the surface "
             "position (frequency `> 0` and below the Nyquist frequency; phase default 0); they add", "none"),
            ("file", "–", "a CSV beside the spec with the header `t,x` (s, m; t increasing), interpolated "
             "linearly and held at its ends; adds to `motion`", "none"))


@dataclass(frozen=True)
class Simulation:
    tissue: Contact = key("tissue", "contact", default=_designed("contact", "the `contact` block"),
                          check="simulated", doc="a `contact:`-style mapping (any law but Maxwell)")
    duration: float = key("duration", "number", default=6.0, sign="positive", unit="s", doc="`> 0`")
    reference: Reference = key("reference", "section", section=Reference, default=EMPTY, check="run")
    noise_std: float = key("noise_std", "number", init=0.0, default=0.0, sign="nonneg", unit="N",
                           doc="Gaussian sensor noise, `>= 0`")
    seed: int = key("seed", "integer", init=0, default=0, low=0, high=MAX_SEED, refuse="an integer from 0 to 2^63 - 1",
                    doc="integer `>= 0`, of the noise (counter-based: the same seed measures the same noise "
                        "everywhere)")
    robot_gain: float = key(  # the true U-to-acceleration gain of the axis (1: ideal)
        "robot_gain", "number", init=1.0, default=1.0, sign="positive", low=ROBOT_GAIN_RANGE[0],
        high=ROBOT_GAIN_RANGE[1], dump="nondefault",
        refuse=f"a gain from {ROBOT_GAIN_RANGE[0]:g} to {ROBOT_GAIN_RANGE[1]:g} (the robot's true U-to-acceleration "
               "factor; 1 is nominal)",
        doc="the true U-to-acceleration gain of the axis, from 1e-6 to 1e6 (draws of `uncertainty.robot.gain` too)")
    velocity_damping: float | None = key(  # None: robot.velocity_damping
        "velocity_damping", "number", init=None, default=None, default_doc="`robot.velocity_damping`",
        sign="nonneg", unit="1/s", dump="set", doc="the true Kv, `>= 0`")
    delay_samples: int = key(
        "delay_samples", "delay", init=0, default=_designed("robot.delay_samples", "`robot.delay_samples`"),
        unit="samples", dump="nondefault", schema="the true loop delay [samples]",
        doc="the true loop delay: the plant receives the command applied this many samples earlier; integer "
            f"`0 ...` 1 s of samples (at most {MAX_DELAY_SAMPLES}: the loop's linear analysis grows with it)")
    sensor_bias: float = key("sensor_bias", "number", init=0.0, default=0.0, unit="N", dump="nondefault",
                             doc="added to the measured force")
    surface: Surface = key(
        "surface", "surface", init=STILL, default=STILL, dump="nondefault", rows=lambda: _surface_rows(),
        schema="the tissue surface's motion along the axis (docs/method.md)")
    start: str = key("start", "choice", init="contact", default="contact", choices=STARTS, dump="nondefault",
                     check="start_law",
                     doc="`contact` (at rest at the equilibrium of `reference.initial`) or `free` (at rest `gap` "
                         "before the surface)")
    gap: float = key("gap", "number", init=0.005, default=0.005, sign="positive", unit="m", only_with=("start", "free"),
                     high=1.0, refuse="a distance from the surface > 0 and at most 1 m",
                     doc="`start: free`: the robot's distance from the surface at t = 0, `> 0`, at most 1 m")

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


def _simulated(attr: str, doc: str) -> Derived:
    return Derived(lambda v: getattr(v["simulation"], attr), doc)


def _tissue_rows() -> tuple:
    return (("model", "–", "a law with a static equilibrium", "`simulation.tissue`'s model"),
            ("<parameter>", "see below", "a number or a distribution of it, `> 0`",
             "`simulation.tissue`'s value (every parameter is required when the model differs)"),
            ("population", "–", "instead of the above: a YAML file (beside the spec, or absolute) listing "
             "`contact:`-style blocks (or `{contact: {...}, indentation_max_m: ..., ...}` entries: the deepest "
             "indentation the member was measured at, written by `identify --population`), drawn uniformly; each "
             "member keeps its own `damping_exponent`", "none"))


@dataclass(frozen=True)
class Uncertainty:
    """What the robustness analysis draws per sample (docs/spec.md, ``uncertainty``)."""

    tissue_model: str
    tissue: Mapping[str, Dist] = key("tissue", "tissue_box", default=EMPTY, rows=_tissue_rows)
    # ^ every parameter of tissue_model (empty with a population); the tissue key also fills
    #   tissue_model, population (tissues drawn uniformly; empty: the parametric tissue),
    #   population_file and population_depth
    population: tuple[Contact, ...]
    population_file: str | None
    gain: Dist = key("robot.gain", "dist", sign="positive", within=ROBOT_GAIN_RANGE,
                     default=_simulated("robot_gain", "`simulation.robot_gain`"), doc="the robot's true gain")
    velocity_damping: Dist = key(
        "robot.velocity_damping", "dist", sign="nonneg", unit="1/s", doc="the true Kv",
        default=Derived(lambda v: v["simulation"].true_velocity_damping(v["robot.velocity_damping"]),
                        "the simulation's Kv"))
    delay_samples: Dist = key("robot.delay_samples", "dist", integer=True, unit="samples", doc="the true loop delay",
                              default=_simulated("delay_samples", "`simulation.delay_samples`"))
    noise_std: Dist = key("sensor.noise_std", "dist", sign="nonneg", unit="N", doc="Gaussian sensor noise",
                          default=_simulated("noise_std", "`simulation.noise_std`"))
    bias: Dist = key("sensor.bias", "dist", unit="N", doc="added to the measured force",
                     default=_simulated("sensor_bias", "`simulation.sensor_bias`"))
    final: Dist = key("reference.final", "dist", sign="positive", unit="N", doc="the set-point after the step",
                      default=Derived(lambda v: v["simulation"].reference.final, "`simulation.reference.final`"))
    samples: int = key("samples", "integer", default=1000, low=1, high=MAX_SAMPLES,
                       refuse=f"an integer from 1 to {MAX_SAMPLES}", doc="the number of draws (1 ... 10^8)")
    seed: int = key("seed", "integer", default=0, low=0, high=MAX_SEED, refuse="an integer from 0 to 2^63 - 1",
                    doc="each sample's values depend on (seed, sample index) alone")
    overshoot_n: float | None = key(  # None: 10 % of each sample's step
        "overshoot_n", "number", sign="positive", unit="N", default=None, dump="set",
        default_doc="10 % of each sample's step (and never under 1e-6 of the force: a rounding-level excursion is "
                    "no overshoot)", doc="the overshoot that counts as a failure, `> 0`")
    population_depth: tuple = ()  # per member: the deepest indentation it was identified on [m], or None
    certify_sigma: float = key(  # certify's box: normal and lognormal ranges truncated at this many std
        "certify_sigma", "number", init=CERTIFY_SIGMA, default=CERTIFY_SIGMA, sign="positive", high=SIGMAS,
        dump="nondefault", unit="std",  # written only when set: older specs keep their hash
        refuse=f"a number of standard deviations > 0 and at most {SIGMAS:g} (the draws' own range)",
        schema="hcsynth certify: normal and lognormal ranges truncated at this many standard deviations (default 3)",
        doc=f"`hcsynth certify` certifies a normal or lognormal parameter over its mean +-this many standard "
            f"deviations (of log X for a lognormal); from > 0 to {SIGMAS:g}")

    surface_frequency: Dist = key(  # a heart or breathing rate away from the modelled one
        "surface.frequency_scale", "dist", init=Dist("fixed", 1.0), default=Dist("fixed", 1.0), default_doc="1 (fixed)", check="drawn_surface", sign="positive",
        within=(0.01, 10.0), dump="nondefault",
        doc="scales the frequency of every sinusoid of `simulation.surface.motion` (a rate away from the one "
            "`design.motion` models), each draw from 0.01 to 10")
    surface_amplitude: Dist = key(
        "surface.amplitude_scale", "dist", init=Dist("fixed", 1.0), default=Dist("fixed", 1.0), default_doc="1 (fixed)", check="drawn_surface", sign="nonneg",
        within=(0.0, 100.0), dump="nondefault",
        doc="scales the amplitude of every sinusoid of `simulation.surface.motion`, each draw from 0 to 100")

    def __reduce__(self):  # picklable (Dask): the read-only mapping travels as a dict
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields["tissue"] = dict(self.tissue)
        return (_uncertainty, (fields,))

    def as_data(self) -> dict:
        return dump(self)


def _uncertainty(fields: dict) -> Uncertainty:
    return Uncertainty(**{**fields, "tissue": MappingProxyType(fields["tissue"])})


_PLANT_ORDERS = "2; 3 for Kelvin–Boltzmann and qlv"


def _contact_rows() -> tuple:
    can = [f"`{k}`" for k, v in LAWS.items() if v.designable]
    cannot = [f"`{k}`" for k, v in LAWS.items() if not v.designable]
    variants = [(k, v.variants) for k, v in LAWS.items() if v.variants]
    rows = [("model", "–", ", ".join(can) + (f" ({', '.join(cannot)} refused: no static stiffness)" if cannot else ""),
             "required"),
            ("<parameter>", "see below", "every parameter of the law, each a finite number `> 0`", "required")]
    for name, vs in variants:
        rows.append(("damping_exponent", "–", f"{name} only: " + " or ".join(f"`{v}`" for v in vs), f"`{vs[0]}`"))
    return tuple(rows)


MAX_TONES = 8  # modelled frequencies x harmonics of design.motion: two observer states each


@dataclass(frozen=True)
class Motion:
    """design.motion: the periodic surface motion the active observer models (an internal model:
    a resonator pair per frequency and harmonic, docs/method.md "Motion rejection")."""

    frequencies: tuple[float, ...] = ()  # [Hz], the fundamentals
    harmonics: int = 1  # tones per fundamental: f, 2 f, ..., harmonics f
    Q: float = 1e-6  # process covariance of each resonator state [(m/s^2)^2]

    @property
    def tones_hz(self) -> tuple[float, ...]:
        return tuple(f * h for f in self.frequencies for h in range(1, self.harmonics + 1))

    @property
    def tone_weights(self) -> tuple[float, ...]:
        """The process covariance of each tone's resonator states: Q for a fundamental, Q / h^2 for
        its h-th harmonic (a physiological motion's harmonics are weaker, and so is their drift)."""
        return tuple(self.Q / h ** 2 for _ in self.frequencies for h in range(1, self.harmonics + 1))

    def as_data(self) -> dict:
        return {"frequencies": list(self.frequencies), "harmonics": self.harmonics, "Q": self.Q}


NO_MOTION = Motion()


def _motion_rows():
    return (("frequencies", "Hz", "the fundamentals of the surface motion to reject, each `> 0`; every tone "
             "(`f`, `2 f`, ..., `harmonics f`) below the Nyquist frequency, at most "
             f"{MAX_TONES} tones in all; not with `observer.gain: time_varying` or a schedule", "none"),
            ("harmonics", "–", "tones per fundamental, integer `1 ...`", "1"),
            ("Q", "(m/s²)²", "process covariance of a fundamental's resonator states, `> 0`; its h-th harmonic's: "
             "`Q / h^2`", "1e-06"))


MAX_REQUIREMENTS = 200  # entries of requirements:
#: a requirement's expression: NAME OP NUMBER (NAME a word or word.word) or a bare keyword
#: (hcsynth.robust.report.Requirement gives the names their meaning)
REQUIREMENT_SYNTAX = re.compile(r"^\s*([a-z_][a-z0-9_]*(?:\.[a-z0-9_]+)?)\s*(<=|>=|==|<|>)\s*"
                                r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$")
REQUIREMENT_KEYWORDS = ("certified", "verified", "misra_clean")
REQUIREMENT_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]{0,39}$")


@dataclass(frozen=True)
class RequirementEntry:
    """One entry of ``requirements:``: its id (default R-1, R-2, ... in order), its text (what it
    means to a reviewer) and its expression (``require``)."""

    id: str
    text: str
    require: str

    def as_data(self) -> dict:
        return {"id": self.id, "text": self.text, "require": self.require}


def _requirements_rows():
    return (("[i]", "–", "a requirement expression (a string), or `{id, text, require}`: `require` an expression "
             "`NAME OP NUMBER` (`p_unstable<=0.01`, `overshoot_n.p95<0.2`, `phase_margin_deg.design>=45`, "
             "`flash_bytes.m4<=4096`) or `certified`, `verified`, `misra_clean` (docs/method.md, \"Requirements and "
             f"the dossier\"); `id` letters, digits and `_.:-`, at most 40, unique; at most {MAX_REQUIREMENTS}",
             "none"),)


MAX_LIFECYCLE_SAMPLES = 65535  # contact_samples, loss_samples: a 16-bit unsigned counter in C


@dataclass(frozen=True)
class Lifecycle:
    """lifecycle: the contact life cycle of the generated controller (docs/method.md, "The contact
    life cycle"): approach at a velocity, engage on contact, freeze on loss, approach again."""

    approach_velocity: float = key(
        "approach_velocity", "number", sign="positive", unit="m/s", high=10.0,
        refuse="a velocity toward the surface > 0 and at most 10 m/s",
        doc="the velocity the axis is driven at toward the surface while out of contact, `> 0`, at most 10 m/s")
    approach_time_constant: float = key(
        "approach_time_constant", "number", default=0.05, sign="positive", unit="s", high=100.0,
        refuse="a time constant > 0 and at most 100 s",
        doc="how fast the axis model's velocity reaches `approach_velocity` (its sampled pole "
            "`exp(-Ts/tau)`), `> 0`")
    contact_force: float = key(
        "contact_force", "number", sign="positive", unit="N",
        doc="contact is made once y >= it for `contact_samples` samples; `> loss_force`, "
            "`< operating_point.force`")
    contact_samples: int = key(
        "contact_samples", "integer", default=3, low=1, high=MAX_LIFECYCLE_SAMPLES,
        refuse=f"an integer from 1 to {MAX_LIFECYCLE_SAMPLES}", doc=f"integer `1 ... {MAX_LIFECYCLE_SAMPLES}`")
    loss_force: float = key(
        "loss_force", "number", sign="nonneg", unit="N", check="below_contact_force",
        doc="contact is lost once y < it for `loss_samples` samples; `>= 0`, `< contact_force`")
    loss_samples: int = key(
        "loss_samples", "integer", default=5, low=1, high=MAX_LIFECYCLE_SAMPLES,
        refuse=f"an integer from 1 to {MAX_LIFECYCLE_SAMPLES}", doc=f"integer `1 ... {MAX_LIFECYCLE_SAMPLES}`")


@dataclass(frozen=True)
class Spec:
    """A validated spec. ``source`` is the file it came from (for messages only).

    The attributes are flat (``spec.force`` is ``operating_point.force``); each field's
    :class:`Key` says where it sits in the YAML."""

    name: str = key("name", "name", doc="C identifier prefix `^[a-z][a-z0-9_]{0,30}$`; every generated symbol "
                                        "starts with it", schema="C prefix of every symbol")
    sample_time: float = key("sample_time", "number", sign="positive", low=MIN_SAMPLE_TIME, high=1.0, unit="s",
                             refuse=f"a sample time in seconds, {MIN_SAMPLE_TIME:g} <= Ts <= 1", schema="Ts [s]",
                             doc="`1e-9 <= Ts <= 1` (below a nanosecond no force loop runs; 1/Ts stays finite)")
    velocity_damping: float = key("robot.velocity_damping", "number", sign="nonneg", unit="1/s",
                                  doc="`Kv >= 0` (eq. 18: `U = xdd + Kv xd`)", schema="Kv [1/s]")
    contact: Contact = key("contact", "contact", check="designable", rows=_contact_rows)
    force: float = key("operating_point.force", "number", sign="positive", unit="N",
                       doc="`F_d > 0`: the linearization point")
    poles: tuple[complex, ...] = key(
        "design.poles", "poles", per_state=True, unit="rad/s",
        doc=f"one continuous pole per plant state ({_PLANT_ORDERS}), real part `< 0`; complex ones as strings "
            "`\"-4+3j\"`, in conjugate pairs")
    observer: Observer = key("observer", "section", section=Observer)
    limits: Limits = key("limits", "section", section=Limits, default=EMPTY, check="plausible_at_force")
    simulation: Simulation = key("simulation", "section", section=Simulation, default=EMPTY)
    precision: str = key("codegen.precision", "choice", init="double", default="double", choices=PRECISIONS,
                         doc="`double` or `float`")
    source: str = field(default="<spec>", compare=False)
    uncertainty: Uncertainty | None = key("uncertainty", "section", section=Uncertainty, init=None, default=None)
    delay_samples: int = key(  # the known loop delay the design is made for
        "robot.delay_samples", "delay", init=0, default=0, most=MAX_DESIGN_DELAY_SAMPLES, unit="samples",
        dump="nondefault", schema="the known loop delay to design for [samples]",
        doc="the known loop delay the design is made for (docs/method.md, \"Delay-aware design\"); integer `0 ...` "
            f"1 s of samples (at most {MAX_DESIGN_DELAY_SAMPLES}: a delay-aware design places a pole and estimates "
            f"a state per sample; beyond {MAX_DESIGN_DELAY_SAMPLES} it is numerically unreliable and slow)")
    delay_poles: tuple[complex, ...] = key(  # of the delay buffer (default z = 0)
        "design.delay_poles", "poles", init=(), default=(), default_doc="all at z = 0", unit="rad/s", dump="set",
        check="one_per_delay",
        doc="with `robot.delay_samples: d`: the `d` poles of the command buffer (continuous, z = exp(s Ts)), real "
            "part `< 0`")
    indentation_max: float | None = key(  # the law's measured range [m]
        "operating_point.indentation_max", "number", init=None, default=None, sign="positive", unit="m", dump="set",
        doc="`> 0`: the deepest indentation the design law was identified on (`identify --emit-spec` writes it); "
            "`design` refuses an equilibrium `x_s` deeper than it (without it: deeper than 0.5 m)")
    schedule: tuple[float, ...] = key(  # the forces of a gain-scheduled design [N]
        "operating_point.schedule", "schedule", init=(), default=(), unit="N", dump="set",
        doc=f"gain scheduling (docs/method.md, \"Gain scheduling\"): 2 to {MAX_SCHEDULE_POINTS} forces, strictly "
            "increasing, all `> 0`, covering `operating_point.force`; a design at each, interpolated; not with "
            "`observer.gain: time_varying`")
    schedule_on: str = key(  # estimate (xa0) or reference (r)
        "operating_point.schedule_on", "choice", init="estimate", default="estimate", choices=SCHEDULE_ON,
        only_with=("schedule", None),
        doc="the scheduling variable: `estimate` (the observer's force estimate) or `reference` (r); only with "
            "`schedule`")
    reference_filter: str = key(  # none, or plant_zero (r filtered by the plant's zero)
        "design.reference_filter", "choice", init="none", default="none", choices=REFERENCE_FILTERS,
        dump="nondefault",
        doc="`plant_zero`: r through a first-order filter whose pole is the sampled plant's zero "
            "`-K_tilde/lambda_tilde`, cancelling it (docs/method.md, \"The reference filter\"); with a schedule it "
            "follows r; not for the elastic law")
    motion: Motion = key(  # the internal model of a periodic surface motion (issue 26)
        "design.motion", "motion", init=NO_MOTION, default=NO_MOTION, dump="nondefault", rows=lambda: _motion_rows(),
        schema="the periodic motion the observer models (docs/method.md)")
    lifecycle: Lifecycle | None = key(  # the contact life cycle (issue 26): absent, the force loop only
        "lifecycle", "section", section=Lifecycle, init=None, default=None, check="lifecycle_design")
    requirements: tuple[RequirementEntry, ...] = key(  # what the dossier traces (issue 27): analysis only
        "requirements", "requirements", init=(), default=(), dump="set", rows=lambda: _requirements_rows(),
        schema="requirements, each with its evidence in hcsynth report (docs/method.md)")

    def as_mapping(self) -> dict:
        """The spec as a file would hold it: :func:`spec_from_dict` reads it back equal."""
        return dump(self)

    def replace(self, **changes) -> "Spec":
        """A new spec with ``changes``, validated as a file would be.

        Keys are the fields of :class:`Spec` (``name``, ``sample_time``,
        ``velocity_damping``, ``contact``, ``force``, ``poles``, ``observer``, ``limits``,
        ``simulation``, ``precision``, ``uncertainty``, ``delay_samples``, ...); nested values may
        be dataclasses or mappings (a mapping for ``observer``, ``limits``, ``simulation`` or
        ``uncertainty`` updates only the keys it names); None (and an empty schedule) means
        the key's default.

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
        known = keys_of(Spec)
        given: set[tuple[str, ...]] = set()
        for name, value in changes.items():
            if name not in known:
                raise SpecError(self.source, name, "an unknown field of Spec", ", ".join(known))
            k = known[name]
            value = _plain(value)
            if k.kind == "poles" and isinstance(value, (list, tuple)):
                try:
                    value = [_pole_text(complex(p)) for p in value]
                except (TypeError, ValueError):
                    pass  # the parser names the field and what it found
            node = data
            for part in k.path[:-1]:
                node = node.setdefault(part, {})
            last = k.path[-1]
            if value is None or (isinstance(value, list) and not value and k.default == ()):
                node.pop(last, None)  # the key's default
                continue
            if k.kind == "section" and isinstance(value, dict):
                mine = set(value)
                value = {**dict(node.get(last) or {}), **value}
                _prune(k.section, value, mine)
            node[last] = value
            given.add(k.path)
        _prune(Spec, data, {"/".join(p) for p in given})
        return _Parser(self.source).spec(data)

    def canonical(self) -> dict:
        """The parsed spec with defaults filled in, as plain JSON-able data (what the hash
        covers): :meth:`as_mapping` with each key's ``hash`` rule (``observer.initial_state``
        left out at its default and ``limits.force_valid_max`` and ``uncertainty.certify_sigma``
        unless set, so that specs older than them keep their hash; ``observer.P0`` and the
        limits always)."""
        return dump(self, hashing=True)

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


ANALYSIS_SECTIONS = ("simulation", "uncertainty", "requirements")  # read by the analyses, never by generate



# ---------------------------------------------------------------------------------
# writing


def _values(obj, prefix: str = "", out: dict | None = None) -> dict:
    """Dotted path -> value of every key of ``obj`` (what a Derived default reads)."""
    out = {} if out is None else out
    for name, k in keys_of(type(obj)).items():
        path = _join(prefix, ".".join(k.path))
        v = getattr(obj, name)
        out[path] = v
        if k.kind == "section" and v is not None:
            _values(v, path, out)
    return out


def _written(k: Key, name: str, obj, values: dict, hashing: bool) -> bool:
    rule = k.hash if hashing and k.hash else k.dump
    v = getattr(obj, name)
    if rule == "set" and (v is None or v == ()):
        return False
    if rule == "nondefault":
        d = k.default
        if isinstance(d, Derived):
            try:
                d = d.of(values)
            except (KeyError, AttributeError):  # outside a spec: against nothing
                d = REQUIRED
        if v == d:
            return False
    if k.only_with and not (hashing and k.hash == "always") and not _allowed(k, getattr(obj, k.only_with[0])):
        return False
    return True


def dump(obj, hashing: bool = False, values: dict | None = None, prefix: str = "") -> dict:
    """A spec dataclass as the YAML mapping a file would hold (``hashing``: with the keys'
    hash rules, :meth:`Spec.canonical`)."""
    values = _values(obj, prefix) if values is None else values
    return _dump_tree(obj, tree_of(type(obj)), hashing, values, prefix)


def _dump_tree(obj, tree: dict, hashing: bool, values: dict, prefix: str) -> dict:
    out = {}
    ks = keys_of(type(obj))
    for yaml_key, node in tree.items():
        path = _join(prefix, yaml_key)
        if isinstance(node, dict):
            sub = _dump_tree(obj, node, hashing, values, path)
            if sub:
                out[yaml_key] = sub
            continue
        k = ks[node]
        if not _written(k, node, obj, values, hashing):
            continue
        v = getattr(obj, node)
        if k.kind == "section":
            if v is None:
                continue
            v = dump(v, hashing, values, path)
            if not v:
                continue
        else:
            v = _to_data(k, v, obj)
        out[yaml_key] = v
    return out


def _to_data(k: Key, v, obj):
    if k.kind == "poles":
        return [_pole_text(p) for p in v]
    if k.kind == "schedule":
        return list(v)
    if k.kind == "contact":
        return v.as_dict()
    if k.kind == "dist":
        return v.as_data()
    if k.kind in ("surface", "motion"):
        return v.as_data()
    if k.kind == "requirements":
        return [r.as_data() for r in v]
    if k.kind == "tissue_box":
        if obj.population_file:
            return {"population": obj.population_file}
        return {"model": obj.tissue_model, **{p: d.as_data() for p, d in v.items()}}
    return v


def _prune(cls: type, data: dict, given: set) -> None:
    """Drop from ``data`` (a mapping of section ``cls``) every key allowed only with a sibling
    value it no longer has, unless its path ("a/b") is in ``given`` (Spec.replace: what the caller set)."""
    ks = keys_of(cls)
    for name, k in ks.items():
        if not k.only_with:
            continue
        node = data
        for part in k.path[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        s = data
        for part in ks[k.only_with[0]].path:
            s = s.get(part) if isinstance(s, dict) else None
        if isinstance(node, dict) and k.path[-1] in node and "/".join(k.path) not in given and not _allowed(k, s):
            del node[k.path[-1]]


def _plain(value):
    """Dataclasses and mappings as plain dicts (for Spec.replace)."""
    if isinstance(value, Contact):
        return value.as_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        if keys_of(type(value)):  # a spec section: as its file would hold it
            return dump(value)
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

    # -- the walk: a section's keys in order, each read by its kind, then its check

    def spec(self, data: Any) -> Spec:
        values: dict = {}
        return self.read(Spec, data, "", values, source=self.src)

    def read(self, cls: type, raw: Any, prefix: str, values: dict, **extra):
        """A section of class ``cls`` from the mapping ``raw`` at dotted path ``prefix``;
        ``values`` collects every key read so far (dotted path -> value: what Derived defaults
        and checks read)."""
        out: dict = {}
        self._read_tree(cls, tree_of(cls), raw, prefix, values, out, prefix)
        return cls(**out, **extra)

    def _read_tree(self, cls: type, tree: dict, raw: Any, prefix: str, values: dict, out: dict, root: str) -> None:
        required = tuple(k for k, v in tree.items() if is_required(cls, v))
        optional = tuple(k for k, v in tree.items() if not is_required(cls, v))
        self.mapping(raw, prefix, required, optional)
        ks = keys_of(cls)
        for yaml_key, node in tree.items():
            path = _join(prefix, yaml_key)
            if isinstance(node, dict):
                sub = raw.get(yaml_key)
                self._read_tree(cls, node, {} if sub is None and not is_required(cls, node) else sub, path, values, out,
                                root)
                continue
            k = ks[node]
            given = yaml_key in raw
            if k.only_with and given and not _allowed(k, out[k.only_with[0]]):
                sib, want = k.only_with
                sib_path = _join(root, ".".join(ks[sib].path))
                if want is None:
                    raise SpecError(self.src, path, f"{yaml_key} without {sib_path}", f"{yaml_key} only with {sib_path}")
                raise SpecError(self.src, path, f"{yaml_key} with {ks[sib].path[-1]}: {out[sib]}",
                                f"{yaml_key} only with {ks[sib].path[-1]}: {want}")
            if given:
                value = getattr(self, "kind_" + k.kind)(raw[yaml_key], path, k, values)
            elif isinstance(k.default, Derived):
                value = getattr(self, "kind_" + k.kind)(k.default.of(values), path, k, values)
            elif k.default is EMPTY:
                value = getattr(self, "kind_" + k.kind)(None, path, k, values)
            else:
                value = k.default
            if k.kind == "tissue_box":  # fills several fields
                out.update(value)
                value = value[node]
            else:
                out[node] = value
            values[path] = value
            if k.check:
                getattr(self, "check_" + k.check)(value, raw, path, values)

    # -- kinds: how a key's value is read

    def kind_name(self, value: Any, fld: str, k: Key, values: dict) -> str:
        return self.name(value, fld)

    def kind_number(self, value: Any, fld: str, k: Key, values: dict) -> float:
        v = self.number(value, fld, positive=k.sign == "positive", nonneg=k.sign == "nonneg")
        if (k.low is not None and not v >= k.low) or (k.high is not None and not v <= k.high):
            raise self.fail(fld, value, k.refuse)
        return v

    def kind_integer(self, value: Any, fld: str, k: Key, values: dict) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not k.low <= value <= k.high:
            raise self.fail(fld, value, k.refuse)
        return value

    def kind_choice(self, value: Any, fld: str, k: Key, values: dict) -> str:
        return self.choice(value, fld, k.choices)

    def kind_delay(self, value: Any, fld: str, k: Key, values: dict) -> int:
        return self.delay(value, fld, values["sample_time"], most=k.most)

    def kind_poles(self, value: Any, fld: str, k: Key, values: dict) -> tuple[complex, ...]:
        return self.poles(value, fld, values["contact"].model if k.per_state else None)

    def kind_schedule(self, value: Any, fld: str, k: Key, values: dict) -> tuple[float, ...]:
        return self.schedule(value, values["operating_point.force"])

    def kind_contact(self, value: Any, fld: str, k: Key, values: dict) -> Contact:
        return value if isinstance(value, Contact) else self.contact(value, fld)

    def kind_motion(self, value: Any, fld: str, k: Key, values: dict) -> Motion:
        """design.motion: fundamentals [Hz], harmonics, the resonators' process covariance."""
        if isinstance(value, Motion):
            return value
        if value is None:
            return NO_MOTION
        self.mapping(value, fld, ("frequencies",), ("harmonics", "Q"))
        ffld = _join(fld, "frequencies")
        freqs = value["frequencies"]
        if not isinstance(freqs, list) or not freqs:
            raise self.fail(ffld, freqs, "a non-empty list of frequencies [Hz]")
        fs = tuple(self.number(f, f"{ffld}[{i}]", positive=True) for i, f in enumerate(freqs))
        h = value.get("harmonics", 1)
        if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_TONES:
            raise self.fail(_join(fld, "harmonics"), h, f"an integer from 1 to {MAX_TONES}")
        q = self.number(value.get("Q", NO_MOTION.Q), _join(fld, "Q"), positive=True)
        m = Motion(frequencies=fs, harmonics=h, Q=q)
        if len(m.tones_hz) > MAX_TONES:
            raise self.fail(fld, f"{len(fs)} frequencies x {h} harmonics", f"at most {MAX_TONES} tones in all")
        nyquist = 0.5 / values["sample_time"]
        for i, f in enumerate(fs):
            if not f * h < nyquist:
                raise self.fail(f"{ffld}[{i}]", freqs[i], f"a frequency whose {h} harmonic(s) stay below the Nyquist "
                                f"frequency {nyquist:g} Hz of sample_time")
        if len(set(m.tones_hz)) != len(m.tones_hz):
            raise self.fail(ffld, freqs, "frequencies whose harmonics are all different (each tone modelled once)")
        return m

    def kind_requirements(self, value: Any, fld: str, k: Key, values: dict) -> tuple:
        """requirements: a list of expressions or {id, text, require}; each expression's syntax here,
        its name's meaning where it is evaluated (hcsynth.robust.report.Requirement)."""
        if not isinstance(value, list) or len(value) > MAX_REQUIREMENTS:
            raise self.fail(fld, value, f"a list of at most {MAX_REQUIREMENTS} requirements (expressions or "
                                        "{id, text, require})")
        out, seen = [], set()
        for i, item in enumerate(value):
            f = f"{fld}[{i}]"
            if isinstance(item, dict):
                self.mapping(item, f, ("require",), ("id", "text"))
                rid, text, expr = item.get("id", f"R-{i + 1}"), item.get("text", ""), item["require"]
            else:
                rid, text, expr = f"R-{i + 1}", "", item
            if not isinstance(expr, str) or not (expr.strip() in REQUIREMENT_KEYWORDS or REQUIREMENT_SYNTAX.match(expr)):
                raise self.fail(_join(f, "require") if isinstance(item, dict) else f, expr,
                                "NAME OP NUMBER (OP one of < <= > >= ==; e.g. p_unstable<=0.01) or one of "
                                + ", ".join(REQUIREMENT_KEYWORDS))
            if not isinstance(rid, str) or not REQUIREMENT_ID.match(rid) or rid in seen:
                raise self.fail(_join(f, "id"), rid, "a new id of letters, digits and _.:- (at most 40)")
            if not isinstance(text, str) or len(text) > 2000:
                raise self.fail(_join(f, "text"), text, "a text of at most 2000 characters")
            seen.add(rid)
            out.append(RequirementEntry(rid, text, expr.strip()))
        return tuple(out)

    def kind_surface(self, value: Any, fld: str, k: Key, values: dict) -> Surface:
        """simulation.surface: sinusoids and/or a CSV trajectory of the surface position."""
        if isinstance(value, Surface):
            return value
        if value is None:
            return STILL
        self.mapping(value, fld, (), ("motion", "file"))
        motion = value.get("motion", [])
        mfld = _join(fld, "motion")
        if not isinstance(motion, list) or len(motion) > MAX_WAVES:
            raise self.fail(mfld, motion, f"a list of at most {MAX_WAVES} {{amplitude: m, frequency: Hz, phase: rad}}")
        nyquist = 0.5 / values["sample_time"]
        waves = []
        for i, w in enumerate(motion):
            where = f"{mfld}[{i}]"
            self.mapping(w, where, ("amplitude", "frequency"), ("phase",))
            a = self.number(w["amplitude"], _join(where, "amplitude"))
            if not abs(a) <= 1.0:
                raise self.fail(_join(where, "amplitude"), w["amplitude"], "an amplitude of at most 1 m")
            f = self.number(w["frequency"], _join(where, "frequency"), positive=True)
            if not f < nyquist:
                raise self.fail(_join(where, "frequency"), w["frequency"],
                                f"a frequency > 0 below the Nyquist frequency {nyquist:g} Hz of sample_time")
            waves.append(Wave(a, f, self.number(w.get("phase", 0.0), _join(where, "phase"))))
        if "file" not in value or value["file"] is None:
            return Surface(motion=tuple(waves))
        t, x = self.surface_file(value["file"], _join(fld, "file"))
        return Surface(motion=tuple(waves), file=value["file"], t=t, x=x)

    def surface_file(self, value: Any, fld: str) -> tuple[tuple, tuple]:
        """A CSV of the surface position: header t,x (s, m), at least two rows, t increasing."""
        if not isinstance(value, str) or not value:
            raise self.fail(fld, value, "the path of a CSV file with the columns t,x")
        base = os.path.dirname(self.src) if not self.src.startswith("<") else "."
        path = value if os.path.isabs(value) else os.path.join(base, value)
        try:
            if not os.path.isfile(path):
                raise SpecError(self.src, fld, f"{value!r}: no such file", "an existing CSV file with the columns t,x")
            if os.path.getsize(path) > SURFACE_FILE_MAX_BYTES:
                raise SpecError(self.src, fld, f"{value!r}, larger than 64 MiB", "a surface file up to 64 MiB")
            with open(path, encoding="utf-8") as f:
                lines = [ln.strip() for ln in f if ln.strip() and not ln.lstrip().startswith("#")]
        except (OSError, UnicodeDecodeError) as e:
            raise SpecError(self.src, fld, f"{value!r}: unreadable ({e.__class__.__name__})",
                            "a CSV file with the columns t,x") from None
        if not lines or [c.strip() for c in lines[0].split(",")] != ["t", "x"]:
            raise SpecError(self.src, fld, f"{value!r} with the header {lines[0][:40]!r}" if lines else f"{value!r}: empty",
                            "the header line t,x (s, m)")
        t, x = [], []
        for n, ln in enumerate(lines[1:], start=2):
            cells = ln.split(",")
            try:
                if len(cells) != 2:
                    raise ValueError
                tv, xv = float(cells[0]), float(cells[1])
            except ValueError:
                raise SpecError(self.src, fld, f"{value!r}, data line {n}: {ln[:40]!r}", "two numbers t,x a line") \
                    from None
            if not (math.isfinite(tv) and math.isfinite(xv) and abs(xv) <= 1.0):
                raise SpecError(self.src, fld, f"{value!r}, data line {n}: {ln[:40]!r}",
                                "finite times and positions of at most 1 m")
            if t and not tv > t[-1]:
                raise SpecError(self.src, fld, f"{value!r}, data line {n}: t = {tv:g} after {t[-1]:g}",
                                "times that increase")
            t.append(tv)
            x.append(xv)
        if len(t) < 2:
            raise SpecError(self.src, fld, f"{value!r} with {len(t)} data line(s)", "at least two samples t,x")
        return tuple(t), tuple(x)

    def check_drawn_surface(self, dist: Dist, raw: Any, fld: str, values: dict) -> None:
        """A drawn scale of the surface's sinusoids needs sinusoids to scale."""
        if dist != Dist("fixed", 1.0) and not values["simulation"].surface.motion:
            raise SpecError(self.src, fld, f"{dist.kind} scales without simulation.surface.motion",
                            "uncertainty.surface with sinusoids in simulation.surface.motion to scale")

    def check_start_law(self, start: str, raw: Any, fld: str, values: dict) -> None:
        model = values["simulation.tissue"].model
        if start == "free" and model not in FREE_START_LAWS:
            raise SpecError(self.src, fld, f"start: free under a {model} tissue",
                            "start: free with an algebraic law (" + ", ".join(FREE_START_LAWS) + "): a lag law's force "
                            "state does not follow the contact being made yet")

    def kind_section(self, value: Any, fld: str, k: Key, values: dict):
        return self.read(k.section, {} if value is None and k.default is EMPTY else value, fld, values)

    def kind_dist(self, value: Any, fld: str, k: Key, values: dict) -> Dist:
        return self.dist(value, fld, positive=k.sign == "positive", nonneg=k.sign == "nonneg", integer=k.integer,
                         within=k.within, ts=values["sample_time"])

    def kind_tissue_box(self, t: Any, fld: str, k: Key, values: dict) -> dict:
        """uncertainty.tissue: a population file, or the model and a distribution per parameter."""
        sim = values["simulation"]
        t = {} if t is None else t
        if not isinstance(t, dict):
            raise self.fail(fld, t, "a mapping: model and parameters, or population: FILE")
        population, pfile, depth = (), None, ()
        if "population" in t:
            self.mapping(t, fld, ("population",))
            pfile = t["population"]
            population, depth = self.population(pfile, _join(fld, "population"))
            model, tissue = population[0].model, {}
        else:
            model = self.choice(t.get("model", sim.tissue.model), _join(fld, "model"),
                                tuple(k for k, v in LAWS.items() if v.designable))
            names = MODEL_PARAMETERS[model]
            self.mapping(t, fld, () if model == sim.tissue.model else names, ("model",) + names)
            tissue = {p: (self.dist(t[p], _join(fld, p), positive=True,
                                    within=EXPONENT_RANGE if p in LAWS[model].exponents else None) if p in t
                          else Dist("fixed", float(sim.tissue.params[p]))) for p in names}
        if model not in FREE_START_LAWS and sim.start == "free":
            raise SpecError(self.src, fld, f"{model} tissues drawn with start: free (simulation)",
                            "start: free with tissues of an algebraic law (" + ", ".join(FREE_START_LAWS) + ")")
        return {"tissue_model": model, "tissue": MappingProxyType(tissue), "population": population,
                "population_file": pfile, "population_depth": depth}

    # -- checks: what needs more than one key, right after the key it is named on

    def check_designable(self, contact: Contact, raw: dict, fld: str, values: dict) -> None:
        if not contact.law.designable:
            raise DesignError(self.src, _join(fld, "model"), contact.law.refusal)

    def check_simulated(self, tissue: Contact, raw: dict, fld: str, values: dict) -> None:
        if not tissue.law.designable:
            raise SpecError(self.src, _join(fld, "model"), tissue.model,
                            "a law with a static equilibrium (Maxwell cannot hold the initial force)")

    def check_one_per_delay(self, poles: tuple, raw: dict, fld: str, values: dict) -> None:
        delay = values["robot.delay_samples"]
        if "delay_poles" in raw and len(poles) != delay:
            raise SpecError(self.src, fld, f"{len(poles)} poles",
                            f"exactly robot.delay_samples = {delay}, one per buffer state")

    def check_above_force_max(self, fvm: float | None, raw: dict, fld: str, values: dict) -> None:
        force_max = values["limits.force_max"]
        if fvm is not None and force_max is not None and not fvm > force_max:
            raise self.fail(fld, raw["force_valid_max"], f"a bound above limits.force_max ({force_max:g} N): samples "
                            "between them must still reach FORCE_LIMIT")

    def check_below_contact_force(self, loss: float, raw: dict, fld: str, values: dict) -> None:
        contact = values[_join(fld.rsplit(".", 1)[0], "contact_force")]
        if not loss < contact:
            raise self.fail(fld, raw["loss_force"], f"a force below lifecycle.contact_force ({contact:g} N): "
                            "between them the contact neither made nor lost")

    def check_lifecycle_design(self, life: "Lifecycle | None", raw: dict, fld: str, values: dict) -> None:
        """The life cycle's contact force below the set-point; a design it can engage (no delay
        buffer, no schedule: the engage sets the estimate of one law without past commands)."""
        if life is None:
            return
        force = values["operating_point.force"]
        if not life.contact_force < force:
            raise self.fail("lifecycle.contact_force", raw["lifecycle"]["contact_force"],
                            f"a force below operating_point.force ({force:g} N): contact must be made before the "
                            "set-point is reached")
        for path, why in (("robot.delay_samples", "a delay buffer"), ("operating_point.schedule", "a schedule")):
            if values[path]:
                raise SpecError(self.src, "lifecycle", f"a life cycle with {path} ({why})",
                                "lifecycle on a design without robot.delay_samples or operating_point.schedule "
                                "(the engage sets the estimate of one law, without past commands)")

    def check_plausible_at_force(self, limits: Limits, raw: dict, fld: str, values: dict) -> None:
        force = values["operating_point.force"]
        if limits.force_valid_max is not None and not limits.force_valid_max > force:
            raise self.fail("limits.force_valid_max", raw["limits"]["force_valid_max"],
                            f"a bound above operating_point.force ({force:g} N): the force sought must be plausible")

    def check_run(self, reference: Reference, raw: dict, fld: str, values: dict) -> None:
        """The simulation's duration: 2 samples at least, its arrays bounded, the step inside it."""
        ts, duration = values["sample_time"], values["simulation.duration"]
        if not (math.isfinite(duration / ts) and 2 <= round(duration / ts) <= MAX_SIMULATION_SAMPLES):
            raise self.fail("simulation.duration", raw.get("duration", 6.0),
                            f"a duration of 2 to {MAX_SIMULATION_SAMPLES} samples of sample_time {ts:g} s "
                            f"(found {duration / ts:.3g} samples)")
        if reference.step_time >= duration:
            raise self.fail("simulation.reference.step_time", (raw.get("reference") or {}).get("step_time", 0.5),
                            f"a time before the end of the run (duration {duration:g} s)")

    # -- the values themselves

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


#: the keys of every fixed section: (required, optional), derived from the dataclasses above
KEYS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]]
_keys_table: dict = {}
_sections(Spec, "", tree_of(Spec), _keys_table)
KEYS = MappingProxyType(_keys_table)
del _keys_table


# ---------------------------------------------------------------------------------
# the key tables of docs/spec.md


def _default_text(k: Key) -> str:
    if k.default_doc is not None:
        return k.default_doc
    d = k.default
    if d is REQUIRED:
        return "required"
    if isinstance(d, Derived):
        return d.doc
    if d is None or d == ():
        return "none"
    if isinstance(d, str):
        return f"`{d}`"
    return f"{d:g}"


def key_rows(cls: type = Spec, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """(key, unit, allowed, default) of every leaf key below ``cls``, in order."""
    rows = []
    for path, k, _ in walk(cls, prefix):
        if k.kind == "section":
            continue
        if k.rows is not None:
            rows.extend((f"{path}.{suffix}", unit, doc, default) for suffix, unit, doc, default in k.rows())
            continue
        rows.append((path, k.unit, k.doc, _default_text(k)))
    return rows


def key_table(section: str | None = None) -> str:
    """The markdown table of docs/spec.md: every key outside ``uncertainty`` (``section`` None)
    or inside it (``section="uncertainty"``)."""
    rows = [r for r in key_rows() if (r[0].split(".")[0] == section if section else
                                      r[0].split(".")[0] != "uncertainty")]
    lines = ["| key | unit | allowed | default |", "|---|---|---|---|"]
    lines += [f"| `{path}` | {unit} | {doc} | {default} |" for path, unit, doc, default in rows]
    return "\n".join(lines) + "\n"
