"""The contact laws: one definition each (docs/method.md, "Contact laws").

Every law is split as ``lag * dF/dt + F = rhs(x, xd)``; the algebraic laws have no lag.
``rhs`` is written with ``+``, ``*`` and ``**`` only, so the one expression builds the
CasADi law (linearization, printed C) and evaluates numpy arrays or Python floats
(simulation, batch, identification) alike.

As a simulated tissue a law never pulls: :func:`tissue_force` is
``F = max(0, law)`` for ``x > 0`` and ``F = 0`` otherwise, and ``x^beta`` is never
evaluated at ``x < 0``. It is written once over an operations table, so numpy and
CasADi (hence the firmware's C) compute the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping

import casadi as ca
import numpy as np

from ..numerics import Interval


#: what a parameter is, for the identification's search and the spec's range checks
KINDS = ("linear", "lag", "exponent")
EXPONENT_RANGE = (0.1, 10.0)  # an exponent: beyond it x^beta under- or overflows at any indentation


@dataclass(frozen=True)
class Law:
    """One contact law and every fact the tool derives its handling from.

    ``rhs(p, x, xd, variant)`` is ``static + damping`` written with ``+``, ``*`` and ``**``
    only; ``lag`` names the parameter multiplying dF/dt (None for the algebraic laws).
    ``units`` and ``kinds`` give each parameter's unit and kind (KINDS: a ``linear``
    coefficient, a ``lag`` time constant, an ``exponent`` checked against EXPONENT_RANGE);
    ``start`` the illustrative parameters ``hcsynth init`` writes (None: not offered);
    ``stiffness`` the parameter the equilibrium's search scales x by (x0 = F / stiffness);
    ``variants`` the values of ``contact.damping_exponent`` the law accepts (the first is the
    default; empty: the key is refused). ``designable`` is False for Maxwell, which has no
    static stiffness. ``strain`` is the elastic response g(x) a lag law is linear in
    (``rhs = K g + eta dg/dt``): None when it is x itself (Kelvin-Boltzmann), x^beta for the
    quasi-linear law. ``third_pole`` is the lag pole ``init`` writes (None: on the plant zero,
    :func:`zero_pole`); ``description`` one line for the docs and ``init``. ``enclosure``
    encloses the linearization at the equilibrium: from intervals of the parameters and the
    force (:class:`hcsynth.numerics.Interval`, keyed like ``params``), the intervals of K_tilde
    and lambda_tilde (the plant's numerator lambda_tilde s + K_tilde; a lag law's time constant
    is read from its ``lag`` parameter) containing every point's; ``hcsynth certify`` needs
    it (None: the law is not certified).
    """

    name: str
    parameters: tuple[str, ...]
    rhs: Callable
    units: Mapping[str, str]
    kinds: Mapping[str, str]
    description: str
    lag: str | None = None
    designable: bool = True
    strain: Callable | None = None
    strain_slope: Callable | None = None  # dg/dx
    start: Mapping[str, float] | None = None
    stiffness: str = "K"
    variants: tuple[str, ...] = ()
    third_pole: float | None = None
    refusal: str = ""  # why a law that is not designable cannot be designed on (printed as the error)
    enclosure: Callable | None = None  # (params, force, variant) -> (K_tilde, lambda_tilde) as numerics.Interval


    def __post_init__(self):
        missing = [k for k in self.parameters if k not in self.units or self.kinds.get(k) not in KINDS]
        if missing or (self.lag is not None and self.kinds.get(self.lag) != "lag"):
            raise ValueError(f"law {self.name}: every parameter needs a unit and a kind of {KINDS} "
                             f"(the lag parameter the kind 'lag'): {missing or [self.lag]}")
        if self.designable and self.stiffness not in self.parameters:
            raise ValueError(f"law {self.name}: stiffness {self.stiffness!r} is not one of its parameters")
        if not self.designable and not self.refusal:
            raise ValueError(f"law {self.name}: a law that is not designable says why (refusal)")
        if self.start is not None and tuple(self.start) != self.parameters:
            raise ValueError(f"law {self.name}: start must give every parameter in order {self.parameters}")

    @property
    def plant_order(self) -> int:
        """Order of the plant U -> F designed on this law (2, or 3 with a lag)."""
        return 3 if self.lag else 2

    @property
    def exponents(self) -> tuple[str, ...]:
        """The parameters checked against EXPONENT_RANGE."""
        return tuple(k for k in self.parameters if self.kinds[k] == "exponent")


def _power(p, x):
    """The quasi-linear law's elastic response x^beta."""
    return x ** p["beta"]


def _power_slope(p, x):
    """d(x^beta)/dx."""
    return p["beta"] * x ** (p["beta"] - 1.0)


def _hc_power(p, damping_exponent: str):
    return p["beta"] if damping_exponent == "beta" else p["beta"] - 1.0


_LINEAR = "linear"
_REGISTRY: dict[str, Law] = {}
_PARAMETERS: dict[str, tuple[str, ...]] = {}
#: every registered law by name (a read-only view: :func:`register_law` adds to it)
LAWS: Mapping[str, Law] = MappingProxyType(_REGISTRY)
#: parameter names of each law (the same view)
MODEL_PARAMETERS: Mapping[str, tuple[str, ...]] = MappingProxyType(_PARAMETERS)


def register_law(law: Law) -> Law:
    """Make ``law`` known to every stage (spec, design, simulation, robustness, identification,
    init, schema, generated code): the one step adding a law takes (docs/extending.md).
    Registering the same name twice is refused."""
    if not isinstance(law, Law):
        raise TypeError(f"register_law takes a Law, not {type(law).__name__}")
    if not law.name.isidentifier() or law.name in _REGISTRY:
        raise ValueError(f"law {law.name!r}: a new identifier (registered: {', '.join(_REGISTRY)})")
    _REGISTRY[law.name] = law
    _PARAMETERS[law.name] = law.parameters
    return law


def _linear_enclosure(p, force, variant="beta"):
    """Elastic and Kelvin-Voigt: x_s = F / K, K_tilde = K, lambda_tilde = b (0 for elastic)."""
    return p["K"], p.get("b", Interval(0.0))


def _hc_enclosure(p, force, variant="beta"):
    """Hunt-Crossley: x_s = (F / K)^(1/beta), K_tilde = K beta x_s^(beta-1), lambda_tilde =
    lambda x_s^beta (or x_s^(beta-1))."""
    beta = p["beta"]
    x_s = ((force / p["K"]).log() / beta).exp()
    k_t = p["K"] * beta * x_s ** (beta - 1.0)
    l_t = p["lambda"] * x_s ** (beta if variant == "beta" else beta - 1.0)
    return k_t, l_t


def _kb_enclosure(p, force, variant="beta"):
    """Kelvin-Boltzmann: the numerator of (eta s + K) / ((gamma s + 1) s (s + Kv)): K_tilde = K,
    lambda_tilde = eta at every force."""
    return p["K"], p["eta"]


def _qlv_enclosure(p, force, variant="beta"):
    """Quasi-linear viscoelasticity: x_s = (F / K)^(1/beta), K_tilde = K beta x_s^(beta-1),
    lambda_tilde = eta beta x_s^(beta-1)."""
    beta = p["beta"]
    x_s = ((force / p["K"]).log() / beta).exp()
    slope = beta * x_s ** (beta - 1.0)
    return p["K"] * slope, p["eta"] * slope


MAXWELL_REASON = ("maxwell has no static stiffness (F -> 0 at constant x): a constant force set-point cannot be "
                  "held, so no controller can be designed on it; design on kelvin_voigt, kelvin_boltzmann, "
                  "hunt_crossley or elastic (maxwell stays available as a law to identify)")

register_law(Law("elastic", ("K",), lambda p, x, xd, de="beta": p["K"] * x, units={"K": "N/m"},
                 kinds={"K": _LINEAR}, description="a spring: F = K x", start={"K": 628.92},
                 enclosure=_linear_enclosure))
register_law(Law("maxwell", ("b", "alpha"), lambda p, x, xd, de="beta": p["b"] * xd, lag="alpha",
                 units={"b": "N s/m", "alpha": "s"}, kinds={"b": _LINEAR, "alpha": "lag"}, designable=False, refusal=MAXWELL_REASON,
                 description="a spring and damper in series: alpha dF/dt + F = b dx/dt (identification only)",
                 stiffness="b"))
register_law(Law("kelvin_voigt", ("K", "b"), lambda p, x, xd, de="beta": p["K"] * x + p["b"] * xd,
                 units={"K": "N/m", "b": "N s/m"}, kinds={"K": _LINEAR, "b": _LINEAR},
                 description="a spring and damper in parallel: F = K x + b dx/dt", start={"K": 629.11, "b": 112.72},
                 enclosure=_linear_enclosure))
# eq. 5; eq. 40's F-double-dot is dF/dt
register_law(Law("kelvin_boltzmann", ("K", "eta", "gamma"),
                 lambda p, x, xd, de="beta": p["K"] * x + p["eta"] * xd, lag="gamma",
                 units={"K": "N/m", "eta": "N s/m", "gamma": "s"}, kinds={"K": _LINEAR, "eta": _LINEAR, "gamma": "lag"},
                 description="the standard linear solid: gamma dF/dt + F = K x + eta dx/dt",
                 start={"K": 636.05, "eta": 156.92, "gamma": 0.052}, third_pole=-25.0, enclosure=_kb_enclosure))
# x^beta damping (Table 1, eq. 39); eq. 6's x^(beta-1) only on request
register_law(Law("hunt_crossley", ("K", "lambda", "beta"),
                 lambda p, x, xd, de="beta": p["K"] * x ** p["beta"] + p["lambda"] * x ** _hc_power(p, de) * xd,
                 units={"K": "N/m^beta", "lambda": "N s/m^(beta+1)", "beta": "-"},
                 kinds={"K": _LINEAR, "lambda": _LINEAR, "beta": "exponent"},
                 description="Hunt-Crossley: F = K x^beta + lambda x^beta dx/dt",
                 start={"K": 2000.0, "lambda": 40000.0, "beta": 1.23}, variants=("beta", "beta_minus_1"),
                 enclosure=_hc_enclosure))
# Fung's quasi-linear viscoelasticity, one Prony term: gamma dF/dt + F = K x^beta + eta d(x^beta)/dt
register_law(Law("qlv", ("K", "eta", "gamma", "beta"),
                 lambda p, x, xd, de="beta": p["K"] * _power(p, x) + p["eta"] * _power_slope(p, x) * xd,
                 units={"K": "N/m^beta", "eta": "N s/m^beta", "gamma": "s", "beta": "-"},
                 kinds={"K": _LINEAR, "eta": _LINEAR, "gamma": "lag", "beta": "exponent"},
                 description="Fung's quasi-linear viscoelasticity, one Prony term: "
                             "gamma dF/dt + F = K x^beta + eta d(x^beta)/dt",
                 lag="gamma", strain=_power, strain_slope=_power_slope,
                 # the paper's stiffness, relaxing to a third of its instantaneous response in 0.5 s (illustrative)
                 start={"K": 2000.0, "eta": 3000.0, "gamma": 0.5, "beta": 1.23}, enclosure=_qlv_enclosure))

DAMPING_EXPONENTS = LAWS["hunt_crossley"].variants


@dataclass(frozen=True)
class Contact:
    """A contact law and its parameters."""

    model: str
    params: Mapping[str, float]
    damping_exponent: str = "beta"  # Hunt-Crossley only: x^beta (default) or x^(beta-1), eq. 6

    def __getitem__(self, key: str) -> float:
        return self.params[key]

    def __reduce__(self):  # picklable (Dask): the read-only mapping travels as a dict
        return (_contact, (self.model, dict(self.params), self.damping_exponent))

    @property
    def law(self) -> Law:
        return LAWS[self.model]

    @property
    def lag(self) -> float:
        """The time constant of dF/dt [s] (0 for the algebraic laws)."""
        name = self.law.lag
        return float(self.params[name]) if name else 0.0

    def as_dict(self) -> dict:
        d = {"model": self.model, **self.params}
        if self.law.variants and self.damping_exponent != self.law.variants[0]:
            d["damping_exponent"] = self.damping_exponent
        return d

    def rhs(self, x, xd):
        """static + damping at (x, xd): floats, numpy arrays or CasADi symbols."""
        return self.law.rhs(self.params, x, xd, self.damping_exponent)

    def strain_rhs(self):
        """(stiffness, damping) of a lag law's right-hand side in its strain g:
        rhs = stiffness g + damping dg/dt (g = x for Kelvin-Boltzmann, x^beta for qlv), read
        off the law at x = 1: rhs(1, 0) = K g(1), rhs(1, 1) - rhs(1, 0) = eta g'(1) (floats,
        or arrays for array parameters)."""
        law = self.law
        if law.strain is None:
            return _scalar(self.rhs(1.0, 0.0)), _scalar(self.rhs(0.0, 1.0))
        s0 = self.rhs(1.0, 0.0)
        return (_scalar(s0 / law.strain(self.params, 1.0)),
                _scalar((self.rhs(1.0, 1.0) - s0) / law.strain_slope(self.params, 1.0)))

    def strain(self, x, ops: "_Ops | None" = None):
        """The elastic response g(max(x, 0)) a lag law is linear in (x itself without ``law.strain``)."""
        xp = (ops or NUMPY).fmax(x, 0.0)
        return xp if self.law.strain is None else self.law.strain(self.params, xp)


def _scalar(v):
    return float(v) if np.ndim(v) == 0 else np.asarray(v, dtype=float)


def _contact(model, params, damping_exponent):
    from types import MappingProxyType

    return Contact(model, MappingProxyType(params), damping_exponent)


class _Ops:
    """The two operations tissue_force needs, for numpy and for CasADi."""

    def __init__(self, where, fmax):
        self.where, self.fmax = where, fmax


NUMPY = _Ops(np.where, np.maximum)
CASADI = _Ops(ca.if_else, ca.fmax)


def tissue_force(contact: Contact, x, xd, lag_force=None, ops: _Ops = NUMPY):
    """The force a simulated tissue pushes with: max(0, law) inside, 0 for x <= 0.

    For the lag laws the law's force is a state of its own (``lag_force``); the
    algebraic laws evaluate ``rhs`` at max(x, 0), so x^beta never sees x < 0.
    """
    raw = lag_force if contact.law.lag else contact.rhs(ops.fmax(x, 0.0), xd)
    return ops.where(x > 0.0, ops.fmax(raw, 0.0), 0.0)


def tissue_force_law(model: str, damping_exponent: str = "beta", name: str = "tissue_force_p") -> ca.Function:
    """:func:`tissue_force` of a law with its parameters as an input:
    F(x, xd, lag_force, p) with p the parameters in the law's order."""
    law = LAWS[model]
    x, xd, fs = ca.SX.sym("x"), ca.SX.sym("xd"), ca.SX.sym("lag_force")
    P = ca.SX.sym("p", len(law.parameters))
    contact = Contact(model, {k: P[i] for i, k in enumerate(law.parameters)}, damping_exponent)
    # common subexpressions once (x^beta appears in both terms of Hunt-Crossley): the same values
    return ca.Function(name, [x, xd, fs, P], [ca.cse(tissue_force(contact, x, xd, fs, CASADI))],
                       ["x", "xd", "lag_force", "p"], ["F"])


def strain_law(model: str, name: str = "tissue_strain_p") -> ca.Function:
    """:meth:`Contact.strain` of a strain law with its parameters as an input: g(x, p)."""
    law = LAWS[model]
    x = ca.SX.sym("x")
    P = ca.SX.sym("p", len(law.parameters))
    contact = Contact(model, {k: P[i] for i, k in enumerate(law.parameters)})
    return ca.Function(name, [x, P], [contact.strain(x, CASADI)], ["x", "p"], ["g"])


def strain_function(contact: Contact, name: str = "tissue_strain") -> ca.Function:
    """:meth:`Contact.strain` as a CasADi function g(x), e.g. to print as C."""
    x = ca.SX.sym("x")
    return ca.Function(name, [x], [contact.strain(x, CASADI)], ["x"], ["g"])


def tissue_force_function(contact: Contact, name: str = "tissue_force") -> ca.Function:
    """:func:`tissue_force` as a CasADi function F(x, xd, lag_force), e.g. to print as C."""
    x, xd, fs = ca.SX.sym("x"), ca.SX.sym("xd"), ca.SX.sym("lag_force")
    return ca.Function(name, [x, xd, fs], [tissue_force(contact, x, xd, fs, CASADI)],
                       ["x", "xd", "lag_force"], ["F"])


def zero_pole(contact) -> float:
    """A lag law's third pole placed on its plant zero -K/eta [rad/s] (the same at every force,
    docs/method.md), kept within -0.01 to -25 rad/s: a slow zero left uncancelled makes a step
    overshoot by its size. The starting specs of ``init`` and ``identify --emit-spec`` use it."""
    K, eta = contact.strain_rhs()
    return -min(25.0, max(0.01, float(f"{K / eta:.4g}")))
