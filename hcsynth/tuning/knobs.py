"""The design knobs ``hcsynth tune`` moves, each in its natural coordinates (docs/method.md,
"Tuning"): the poles as log-magnitudes (and angles for conjugate pairs), the observer's
weights as log10, and the design tissue as a quantile of the uncertainty's tissue
distributions. A knob reads its coordinates off a spec and writes them back as the changes
:meth:`hcsynth.spec.Spec.replace` takes; nothing else of the spec moves.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from ..distributions import FAMILIES
from ..errors import SpecError
from ..physics.laws import Contact

POLE_MIN, POLE_MAX_NYQUIST = 0.1, 0.05  # rad/s; at most this fraction of the Nyquist frequency pi/Ts
WEIGHT_DECADES = 4.0  # an observer weight moves within this many decades of its value in the spec
ANGLE_MIN = math.pi / 2 + 0.05  # a complex pair's angle from the positive real axis: left half plane
QUANTILE_RANGE = (0.02, 0.98)
WEIGHTS = ("Qx", "Qp", "R")
DEFAULT_OBJECTIVE = "rise_time_s.p95"  # the statistic tune minimizes unless told


@dataclass(frozen=True)
class Knob:
    """One design knob: ``names`` of its coordinates, their bounds, how to read them from a
    spec and write them into its changes."""

    name: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    kind: str  # poles | weight | tissue
    shape: tuple = ()  # poles: "r" or "c" per real pole / conjugate pair, in the spec's order

    def read(self, spec) -> np.ndarray:
        if self.kind == "poles":
            out = []
            for s, p in _groups(spec.poles):
                out += [math.log(-p.real)] if s == "r" else [math.log(abs(p)), abs(cmath.phase(p))]
            return np.array(out)
        if self.kind == "weight":
            return np.array([math.log10(getattr(spec.observer, self.name))])
        return np.array([0.5])  # the design tissue: the median draw is where the search starts

    def write(self, spec, x: np.ndarray) -> dict:
        """The changes for :meth:`Spec.replace` that put this knob at coordinates ``x``."""
        if self.kind == "poles":
            poles, i = [], 0
            for s in self.shape:
                if s == "r":
                    poles.append(-math.exp(x[i]))
                    i += 1
                else:
                    p = cmath.rect(math.exp(x[i]), x[i + 1])
                    poles += [p, p.conjugate()]
                    i += 2
            return {"poles": poles}
        if self.kind == "weight":
            return {"observer": {self.name: float(10.0 ** x[0])}}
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
    top = POLE_MAX_NYQUIST * math.pi / spec.sample_time
    shape, names, lower, upper = [], [], [], []
    for k, (s, _) in enumerate(_groups(spec.poles), 1):
        if s == "c":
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
    """Why the design tissue cannot be tuned (None: it can)."""
    unc = spec.uncertainty
    if unc is None or unc.population:
        return "it is tuned as a quantile of a parametric uncertainty.tissue (not a population)"
    if unc.tissue_model != spec.contact.model:
        return f"uncertainty.tissue is {unc.tissue_model}, the design law {spec.contact.model}"
    if not any(d.kind in FAMILIES for d in unc.tissue.values()):
        return "no parameter of uncertainty.tissue is uncertain"
    return None


KNOBS = ("poles",) + WEIGHTS + ("tissue",)


def knobs(spec, free=None) -> tuple[list[Knob], list[str]]:
    """The knobs to move (``free``: their names, of KNOBS; None: every one the spec allows) and
    what was left out and why (one line each)."""
    free = list(KNOBS) if free is None else list(free)
    unknown = [f for f in free if f not in KNOBS]
    if unknown or not free:
        raise SpecError("<arguments>", "--free", repr(unknown[0] if unknown else ""), "one of " + ", ".join(KNOBS))
    out, left = [], []
    for name in dict.fromkeys(free):
        if name == "poles":
            out.append(_pole_knob(spec))
        elif name in WEIGHTS:
            v = getattr(spec.observer, name)
            c = math.log10(v)
            out.append(Knob(name, (f"observer.{name}.log10",), (c - WEIGHT_DECADES,), (c + WEIGHT_DECADES,), "weight"))
        else:
            why = _tissue_offered(spec)
            if why is None:
                out.append(Knob("tissue", ("tissue.quantile",), (QUANTILE_RANGE[0],), (QUANTILE_RANGE[1],), "tissue"))
            else:
                left.append(f"tissue: {why}")
    return out, left


def read(knob_list: list[Knob], spec) -> np.ndarray:
    """Every knob's coordinates, concatenated."""
    return np.concatenate([k.read(spec) for k in knob_list])


def apply(knob_list: list[Knob], spec, x: np.ndarray):
    """The spec with the knobs at ``x`` (validated as a file would be: a SpecError if not)."""
    changes, i = {}, 0
    for k in knob_list:
        n = len(k.names)
        for key, value in k.write(spec, np.asarray(x[i:i + n], dtype=float)).items():
            if key == "observer" and "observer" in changes:
                changes["observer"].update(value)
            else:
                changes[key] = value
        i += n
    return spec.replace(**changes)


def bounds(knob_list: list[Knob]) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate([k.lower for k in knob_list]).astype(float),
            np.concatenate([k.upper for k in knob_list]).astype(float))
