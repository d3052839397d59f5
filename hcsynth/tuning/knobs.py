"""The design knobs ``hcsynth tune`` moves, each in its natural coordinates (docs/method.md,
"Tuning"): the poles as log-magnitudes (and angles for conjugate pairs), the observer's
weights as log10, the design tissue as a quantile of the uncertainty's tissue distributions
(or a member of its population), the delay poles as their radius in the z-plane; and the
discrete ones as an index into their levels: the designed delay, a schedule's grid (off or
a number of forces over the set-point range), its variable, and the reference filter. A knob
reads its coordinates off a spec and writes them back as the changes
:meth:`hcsynth.spec.Spec.replace` takes; nothing else of the spec moves.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from ..distributions import FAMILIES
from ..errors import SpecError
from ..physics.laws import LAWS, Contact, zero_pole
from ..spec import MAX_DESIGN_DELAY_SAMPLES, REFERENCE_FILTERS, SCHEDULE_ON

POLE_MIN, POLE_MAX_NYQUIST = 0.1, 0.05  # rad/s; at most this fraction of the Nyquist frequency pi/Ts
WEIGHT_DECADES = 4.0  # an observer weight moves within this many decades of its value in the spec
ANGLE_MIN = math.pi / 2 + 0.05  # a complex pair's angle from the positive real axis: left half plane
QUANTILE_RANGE = (0.02, 0.98)
WEIGHTS = ("Qx", "Qp", "R")
DEFAULT_OBJECTIVE = "rise_time_s.p95"  # the statistic tune minimizes unless told
DELAY_RADIUS_MAX = 0.9  # the delay poles' z-plane radius: 0 (the default, z = 0) to this
SCHEDULE_POINTS = (2, 3, 4, 6, 8)  # a schedule's grid sizes offered (geometric over the set-points)


@dataclass(frozen=True)
class Knob:
    """One design knob: ``names`` of its coordinates, their bounds, how to read them from a
    spec and write them into its changes. A discrete knob (``levels`` not empty) has one
    coordinate, the index of its level (0 .. len(levels) - 1); the spec's own value is a level."""

    name: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    kind: str  # poles | weight | tissue | member | delay_poles | level
    shape: tuple = ()  # poles: "r", "z" (on the plant zero) or "c" per real pole / pair, in the spec's order
    levels: tuple = ()  # a discrete knob's values (kind level: of the Spec field ``field``; member: indices)
    field: str = ""

    @property
    def discrete(self) -> bool:
        return bool(self.levels)

    def read(self, spec) -> np.ndarray:
        if self.kind == "poles":
            out = []
            for s, (_, p) in zip(self.shape, _groups(spec.poles)):
                out += ([math.log(-p.real)] if s == "r" else [math.log(p.real / zero_pole(spec.contact))] if s == "z"
                        else [math.log(abs(p)), abs(cmath.phase(p))])
            return np.array(out)
        if self.kind == "weight":
            return np.array([math.log10(getattr(spec.observer, self.name))])
        if self.kind == "level":
            return np.array([float(self.levels.index(getattr(spec, self.field)))])
        if self.kind == "member":
            return np.array([0.0])  # the spec's own design tissue
        if self.kind == "delay_poles":
            if not spec.delay_poles:
                return np.array([0.0])
            return np.array([min(DELAY_RADIUS_MAX, float(np.mean([abs(cmath.exp(p * spec.sample_time))
                                                                  for p in spec.delay_poles])))])
        return np.array([0.5])  # the design tissue: the median draw is where the search starts

    def level(self, x: np.ndarray):
        """A discrete knob's value at coordinate ``x``."""
        return self.levels[int(min(len(self.levels) - 1, max(0, round(float(x[0])))))]

    def label(self, x: np.ndarray) -> str:
        """A discrete knob's level at ``x`` as a person reads it."""
        v = self.level(x)
        if self.kind == "member":
            return "the spec's own tissue" if v is None else f"member {v}"
        if self.field == "schedule":
            return "off" if not v else "[" + ", ".join(f"{f:g}" for f in v) + "] N"
        return str(v)

    def write(self, spec, x: np.ndarray, changes: dict) -> dict:
        """The changes for :meth:`Spec.replace` that put this knob at coordinates ``x``
        (``changes``: what the knobs before it write, for the ones that depend on them)."""
        if self.kind == "poles":
            poles, i = [], 0
            for s in self.shape:
                if s in ("r", "z"):  # a pole on the plant zero follows the design tissue (written before it)
                    poles.append(-math.exp(x[i]) if s == "r"
                                 else zero_pole(changes.get("contact", spec.contact)) * math.exp(x[i]))
                    i += 1
                else:
                    p = cmath.rect(math.exp(x[i]), x[i + 1])
                    poles += [p, p.conjugate()]
                    i += 2
            return {"poles": poles}
        if self.kind == "weight":
            return {"observer": {self.name: float(10.0 ** x[0])}}
        if self.kind == "level":
            v = self.level(x)
            if self.field == "delay_samples":
                out = {"delay_samples": v, "delay_poles": spec.delay_poles if v == spec.delay_samples else None}
                if "delay_samples" not in spec.as_mapping().get("simulation", {}):
                    # the true delay follows the designed one unless set: keep it where it was
                    out["simulation"] = {"delay_samples": spec.simulation.delay_samples}
                return out
            if self.field == "schedule_on":
                return {"schedule_on": v if changes.get("schedule", spec.schedule) else None}
            if self.field == "schedule":
                return {"schedule": v} if v else {"schedule": None, "schedule_on": None}
            return {self.field: v}
        if self.kind == "delay_poles":
            d = changes.get("delay_samples", spec.delay_samples)
            r = float(x[0])
            return {"delay_poles": [math.log(r) / spec.sample_time] * d if d and r > 0.0 else None}
        if self.kind == "member":
            v = self.level(x)
            if v is None:
                return {}
            unc = spec.uncertainty
            depth = unc.population_depth[v] if v < len(unc.population_depth) else None
            return {"contact": unc.population[v], "indentation_max": depth}
        unc = spec.uncertainty
        q = np.array([float(x[0])])
        params = {k: float(FAMILIES[d.kind].quantile(d.a, d.b, q)[0]) if d.kind in FAMILIES else float(d.a)
                  for k, d in unc.tissue.items()}
        return {"contact": Contact(unc.tissue_model, params, spec.contact.damping_exponent)}


def _groups(poles) -> list[tuple[str, complex]]:
    """The poles as ("r", p) for a real one and ("c", p) for a conjugate pair (p with
    Im p > 0), in the order they first appear."""
    rest, out = list(poles), []
    while rest:
        p = rest.pop(0)
        if p.imag == 0:
            out.append(("r", p))
        else:
            if p.conjugate() in rest:
                rest.remove(p.conjugate())
            out.append(("c", complex(p.real, abs(p.imag))))
    return out


def _pole_knob(spec) -> Knob:
    """Each real pole as log|p|, each pair as log|p| and its angle; a real pole that sits on a lag
    law's plant zero (:func:`zero_pole` of the design tissue, as ``init`` and ``identify`` place
    it) as log(p / zero), so that it stays on the zero when the design tissue moves."""
    top = POLE_MAX_NYQUIST * math.pi / spec.sample_time
    shape, names, lower, upper = [], [], [], []
    zero = zero_pole(spec.contact) if LAWS[spec.contact.model].lag else None
    on_zero = next((p for s, p in _groups(spec.poles) if s == "r" and p.real == zero), None)
    for k, (s, p) in enumerate(_groups(spec.poles), 1):
        if on_zero is not None and p == on_zero:
            on_zero = None  # the first pole on the zero; another one at the same place moves freely
            shape.append("z")
            names.append(f"pole{k}.log_to_plant_zero")
            lower.append(math.log(POLE_MIN / -zero))
            upper.append(math.log(top / -zero))
        elif s == "c":
            shape.append("c")
            names += [f"pole{k}.log_magnitude", f"pole{k}.angle_rad"]
            lower += [math.log(POLE_MIN), ANGLE_MIN]
            upper += [math.log(top), math.pi]
        else:
            shape.append("r")
            names.append(f"pole{k}.log_magnitude")
            lower.append(math.log(POLE_MIN))
            upper.append(math.log(top))
    return Knob("poles", tuple(names), tuple(lower), tuple(upper), "poles", tuple(shape))


def _tissue_offered(spec) -> str | None:
    """Why the design tissue cannot be tuned as a quantile (None: it can)."""
    unc = spec.uncertainty
    if unc is None:
        return "there is no uncertainty block"
    if unc.tissue_model != spec.contact.model:
        return f"uncertainty.tissue is {unc.tissue_model}, the design law {spec.contact.model}"
    if not any(d.kind in FAMILIES for d in unc.tissue.values()):
        return "no parameter of uncertainty.tissue is uncertain"
    return None


def _true_delays(spec) -> tuple[int, int]:
    """The smallest and largest true loop delay the uncertainty draws."""
    d = spec.uncertainty.delay_samples
    lo, hi = d.support()
    return int(lo), int(hi)


def _set_points(spec) -> tuple[float, float]:
    """The range a schedule covers: the set-points drawn and the design force."""
    lo, hi = spec.uncertainty.final.support()
    return min(lo, spec.force), max(hi, spec.force)


def _grid(lo: float, hi: float, n: int) -> tuple[float, ...]:
    """n forces from lo to hi, geometrically spaced (4 significant digits, the ends exact)."""
    pts = [lo] + [float(f"{v:.4g}") for v in np.geomspace(lo, hi, n)[1:-1]] + [hi]
    return tuple(sorted(set(pts)))


def _levels(own, offered) -> tuple:
    """The spec's own value first, then the offered ones not equal to it."""
    return (own,) + tuple(v for v in offered if v != own)


def _level_knob(name: str, field: str, levels: tuple) -> Knob:
    return Knob(name, (name,), (0.0,), (float(len(levels) - 1),), "level", levels=levels, field=field)


KNOBS = ("poles",) + WEIGHTS + ("tissue", "delay", "delay_poles", "schedule", "schedule_on", "reference_filter")


def _offer(name: str, spec) -> tuple[Knob | None, str | None]:
    """The knob ``name`` for ``spec``, or why the spec does not allow it."""
    unc = spec.uncertainty
    if name == "poles":
        return _pole_knob(spec), None
    if name in WEIGHTS:
        c = math.log10(getattr(spec.observer, name))
        return Knob(name, (f"observer.{name}.log10",), (c - WEIGHT_DECADES,), (c + WEIGHT_DECADES,), "weight"), None
    if name == "tissue":
        if unc is not None and unc.population:
            return Knob("tissue", ("tissue.member",), (0.0,), (float(len(unc.population)),), "member",
                        levels=(None,) + tuple(range(len(unc.population)))), None
        why = _tissue_offered(spec)
        if why is not None:
            return None, why
        return Knob("tissue", ("tissue.quantile",), (QUANTILE_RANGE[0],), (QUANTILE_RANGE[1],), "tissue"), None
    if name in ("delay", "delay_poles"):
        top = min(MAX_DESIGN_DELAY_SAMPLES, _true_delays(spec)[1])
        if top == 0 and spec.delay_samples == 0:
            return None, "the loop has no delay (uncertainty.robot.delay_samples is 0)"
        if name == "delay":
            return _level_knob("delay_samples", "delay_samples", _levels(spec.delay_samples, range(top + 1))), None
        return Knob("delay_poles", ("delay_poles.z_radius",), (0.0,), (DELAY_RADIUS_MAX,), "delay_poles"), None
    if name in ("schedule", "schedule_on"):
        lo, hi = _set_points(spec)
        if spec.observer.gain == "time_varying":
            return None, "a schedule is not for observer.gain: time_varying"
        if not hi > lo:
            return None, "the set-point does not vary (uncertainty.reference.final is fixed at the design force)"
        if name == "schedule":
            return _level_knob("schedule", "schedule", _levels(spec.schedule, [()] + [_grid(lo, hi, n)
                                                                            for n in SCHEDULE_POINTS])), None
        return _level_knob("schedule_on", "schedule_on", _levels(spec.schedule_on, SCHEDULE_ON)), None
    if spec.contact.model == "elastic":
        return None, "the elastic law's plant has no zero to cancel"
    return _level_knob("reference_filter", "reference_filter", _levels(spec.reference_filter, REFERENCE_FILTERS)), None


def knobs(spec, free=None) -> tuple[list[Knob], list[str]]:
    """The knobs to move (``free``: their names, of KNOBS; None: every one the spec allows) and
    what was left out and why (one line each)."""
    free = list(KNOBS) if free is None else list(free)
    unknown = [f for f in free if f not in KNOBS]
    if unknown or not free:
        raise SpecError("<arguments>", "--free", repr(unknown[0] if unknown else ""), "one of " + ", ".join(KNOBS))
    out, left = [], []
    for name in sorted(dict.fromkeys(free), key=KNOBS.index):  # dependents after what they depend on
        k, why = _offer(name, spec)
        if k is None:
            left.append(f"{name}: {why}")
        else:
            out.append(k)
    if not out:  # nothing can move: one clear refusal rather than an empty search
        allowed = [n for n in KNOBS if _offer(n, spec)[0] is not None]
        raise SpecError("<arguments>", "--free", f"{', '.join(free)}, none of which the spec allows ({'; '.join(left)})",
                        "a knob the spec allows: " + ", ".join(allowed))
    return out, left


def read(knob_list: list[Knob], spec) -> np.ndarray:
    """Every knob's coordinates, concatenated."""
    return np.concatenate([k.read(spec) for k in knob_list])


def apply(knob_list: list[Knob], spec, x: np.ndarray):
    """The spec with the knobs at ``x`` (validated as a file would be: a SpecError if not)."""
    changes = {}
    at = np.cumsum([0] + [len(k.names) for k in knob_list])
    first = sorted(range(len(knob_list)), key=lambda j: knob_list[j].kind not in ("tissue", "member"))
    for j in first:  # the design tissue first (a pole on its plant zero follows it), then in order
        k = knob_list[j]
        for key, value in k.write(spec, np.asarray(x[at[j]:at[j + 1]], dtype=float), changes).items():
            if isinstance(value, dict) and isinstance(changes.get(key), dict):
                changes[key].update(value)
            else:
                changes[key] = value
    return spec.replace(**changes)


def bounds(knob_list: list[Knob]) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate([k.lower for k in knob_list]).astype(float),
            np.concatenate([k.upper for k in knob_list]).astype(float))


def discrete(knob_list: list[Knob]) -> np.ndarray:
    """Per coordinate: whether it indexes a discrete knob's levels."""
    return np.concatenate([[k.discrete] * len(k.names) for k in knob_list]).astype(bool)


def draw(knob_list: list[Knob], rng) -> np.ndarray:
    """A point drawn uniformly in the knobs' box (a discrete coordinate: each level equally likely)."""
    lo, hi = bounds(knob_list)
    u = rng.random(len(lo))
    return np.where(discrete(knob_list), np.floor(u * (hi - lo + 1.0)).clip(0.0, hi - lo) + lo, lo + u * (hi - lo))


def labels(knob_list: list[Knob], x: np.ndarray, precise: bool = False) -> list[tuple[str, str]]:
    """(coordinate name, value as read) of every knob at ``x``; a discrete knob by its level, a
    continuous coordinate to 4 significant digits (``precise``: in full, as repr)."""
    out, i = [], 0
    for k in knob_list:
        n = len(k.names)
        if k.discrete:
            out.append((k.names[0], k.label(x[i:i + 1])))
        else:
            out += [(nm, repr(float(v)) if precise else f"{v:.4g}") for nm, v in zip(k.names, x[i:i + n])]
        i += n
    return out
