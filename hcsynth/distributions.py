"""The families of an uncertain number's distribution: one definition each.

A family is read from ``{dist: <name>, <a>: ..., <b>: ...}`` in a spec's ``uncertainty:``
block. Everything the tool does with it comes from its :class:`Family`: the spec's checks
(``problem``), the range its draws fall in (``support``, which the spec's range checks,
certification's box and the docs use), the draws from uniforms (``quantile``, the one
transform :mod:`hcsynth.robust.sampling` applies) and the JSON Schema of its keys.
``fixed`` (a plain number) and ``choice`` (``values``, equally likely) are structural and
live in :class:`hcsynth.spec.Dist` itself. :func:`register_distribution` adds a family
(docs/extending.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from .rng import ndtri

SIGMAS = 6.0  # draws beyond this many standard deviations have probability 2e-9: the support's width
LOGNORMAL_MAX_CV = 1e3  # std / mean of a lognormal draw


def _exp(x: float) -> float:
    """exp without OverflowError: inf beyond the double range."""
    return math.exp(x) if x < 709.0 else math.inf


@dataclass(frozen=True)
class Family:
    """One distribution family of two parameters ``a`` and ``b`` (YAML keys ``keys``).

    ``problem(a, b, sign)`` returns None, or (the key at fault or None for the whole field,
    what is allowed) for parameters the family refuses; ``sign`` is "positive", "nonneg" or
    "" for a field whose values must be > 0, >= 0, or any number. ``support(a, b)`` is the
    range the draws fall in (within SIGMAS standard deviations for an unbounded family);
    ``quantile(a, b, u)`` the draws from uniforms ``u`` in [0, 1) (numpy arrays).
    ``b_sign`` is the JSON Schema's constraint on ``b`` ("nonneg", or "item": the field's own).
    """

    name: str
    keys: tuple[str, str]
    description: str
    problem: Callable[[float, float, str], tuple[str | None, str] | None]
    support: Callable[[float, float], tuple[float, float]]
    quantile: Callable[[float, float, np.ndarray], np.ndarray]
    b_sign: str = "nonneg"
    a_any: bool = False  # the schema lets ``a`` be any number (a normal's mean), the parser checks the rest
    truncated: Callable[[float, float, float], tuple[float, float]] | None = None  # (a, b, k): within k std

    def certified_range(self, a: float, b: float, sigmas: float) -> tuple[float, float]:
        """The range ``hcsynth certify`` certifies: an unbounded family's within ``sigmas``
        standard deviations (``truncated``), a bounded one's support."""
        return self.truncated(a, b, sigmas) if self.truncated is not None else self.support(a, b)


def _uniform_problem(a, b, sign):
    if not a <= b:
        return "high", f"a number >= low ({a!r})"
    if (sign == "positive" and not a > 0) or (sign == "nonneg" and not a >= 0):
        return "low", "a number > 0" if sign == "positive" else "a number >= 0"
    return None


def _normal_problem(a, b, sign):
    if not b >= 0:
        return "std", "a standard deviation >= 0"
    if sign and not a - SIGMAS * b > 0:
        return None, "a normal distribution that stays > 0 (mean > 6 std), or lognormal"
    return None


def lognormal_params(a: float, b: float) -> tuple[float, float]:
    """(mu, sigma) of log X for a lognormal X of mean ``a`` and standard deviation ``b``."""
    s2 = math.log1p((b / a) ** 2)
    return math.log(a) - 0.5 * s2, math.sqrt(s2)


def _lognormal_problem(a, b, sign):
    if not b >= 0:
        return "std", "a standard deviation >= 0"
    if not a > 0:
        return "mean", "a mean > 0 (lognormal)"
    if not b <= LOGNORMAL_MAX_CV * a:
        return "std", (f"a standard deviation at most {LOGNORMAL_MAX_CV:g} times the mean (lognormal: beyond it "
                       "the draws over- and underflow)")
    return None


def _lognormal_support(a, b):
    mu, sigma = lognormal_params(a, b)
    return _exp(mu - SIGMAS * sigma), _exp(mu + SIGMAS * sigma)


def _lognormal_truncated(a, b, k):
    mu, sigma = lognormal_params(a, b)
    return _exp(mu - k * sigma), _exp(mu + k * sigma)


def _lognormal_quantile(a, b, u):
    mu, sigma = lognormal_params(a, b)
    return np.exp(mu + sigma * ndtri(u))


_REGISTRY: dict[str, Family] = {}
#: every registered family by name (a read-only view: :func:`register_distribution` adds to it)
FAMILIES: Mapping[str, Family] = MappingProxyType(_REGISTRY)
STRUCTURAL = ("choice",)  # written {dist: choice, values: [...]}: handled by the spec's Dist itself


def register_distribution(family: Family) -> Family:
    """Make ``family`` a value of ``dist:`` in every uncertain field (spec, schema, sampling):
    the one step adding a distribution takes. Registering a name twice is refused."""
    if not isinstance(family, Family):
        raise TypeError(f"register_distribution takes a Family, not {type(family).__name__}")
    if not family.name.isidentifier() or family.name in _REGISTRY or family.name in STRUCTURAL + ("fixed",):
        raise ValueError(f"distribution {family.name!r}: a new identifier (registered: {', '.join(names())})")
    if len(family.keys) != 2 or "dist" in family.keys or len(set(family.keys)) != 2:
        raise ValueError(f"distribution {family.name!r}: two parameter keys other than 'dist'")
    _REGISTRY[family.name] = family
    return family


def names() -> tuple[str, ...]:
    """The values ``dist:`` accepts: every family, then choice."""
    return tuple(_REGISTRY) + STRUCTURAL


register_distribution(Family("normal", ("mean", "std"), "normal of mean and standard deviation (draws within "
                             "6 std)", _normal_problem, lambda a, b: (a - SIGMAS * b, a + SIGMAS * b),
                             lambda a, b, u: a + b * ndtri(u), a_any=True,
                             truncated=lambda a, b, k: (a - k * b, a + k * b)))
register_distribution(Family("lognormal", ("mean", "std"), "lognormal of the quantity's own mean and standard "
                             "deviation (draws within 6 std of log X)", _lognormal_problem, _lognormal_support,
                             _lognormal_quantile, truncated=_lognormal_truncated))
register_distribution(Family("uniform", ("low", "high"), "uniform from low to high", _uniform_problem,
                             lambda a, b: (a, b), lambda a, b, u: a + (b - a) * u, b_sign="item"))

__all__ = ["FAMILIES", "Family", "LOGNORMAL_MAX_CV", "SIGMAS", "lognormal_params", "names", "register_distribution"]
