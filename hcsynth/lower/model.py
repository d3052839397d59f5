"""The controller model: a Design lowered once, for every backend to print or run.

:func:`lower` turns a :class:`~hcsynth.control.design.Design` and a numeric type into a
:class:`ControllerModel`: the straight-line program of one sample, the initial state and
covariance, the safety rules as data, the constants and the facts of the banner.
Every consumer (the Python reference and batch, the C and Eigen printers, verify, the
firmware harness, the benchmarks) reads this one object and re-derives nothing.

The safety rules (docs/method.md, "Safety rules") are data of the model
(``ControllerModel.rules``, :func:`safety_rules`): the Python backend interprets them and the
C-family templates print them, in the order every backend applies them to a sample whose
program has been evaluated:

1. y above ``force_max``: ``FORCE_LIMIT``, on every sample whatever else is wrong with it
   (a NaN is never above; +Inf is);
2. a non-finite y or r: ``NONFINITE_INPUT``; the sample is discarded (state kept, the
   last command returned);
3. otherwise a finite y beyond +-``force_valid_max`` (a sensor glitch, not a force):
   ``IMPLAUSIBLE_INPUT``, discarded the same way;
4. otherwise a non-finite command or new state (overflow): ``NUMERIC``, discarded the
   same way;
5. the command beyond +-``u_max``: clamped, ``SATURATED``; the clamped command is the
   one the observer predicts with next sample.

Fault bits are sticky from ``init`` on.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..version import __version__
from .lifecycle import LifecycleModel, lifecycle_model
from .numeric import Numeric, numeric
from .program import Bit, Program, packed, program, scheduled_program
from ..errors import DesignError, SpecError


FAULTS = (
    Bit("NONFINITE_INPUT", 1, "y or r was NaN or infinite: sample ignored, last command returned"),
    Bit("FORCE_LIMIT", 2, "measured force above limits.force_max"),
    Bit("SATURATED", 4, "command clamped to +-limits.u_max"),
    Bit("NUMERIC", 8, "non-finite result discarded: state kept, last command returned"),
    Bit("IMPLAUSIBLE_INPUT", 16, "|y| above limits.force_valid_max: sample ignored, last command returned"),
)
FAULT = {f.name: f.bit for f in FAULTS}


@dataclass(frozen=True)
class SafetyRule:
    """One safety rule: the fault bit it sets, what it tests (RULE_TESTS), what happens to the
    sample (``flag``: it goes on; ``discard``: the state is kept and the last command returned,
    once per sample, the first discarding rule naming the fault; ``clamp``: the command limited to
    +-limit), and the limit it compares with (None: none needed)."""

    fault: str
    test: str
    action: str
    limit: float | None = None


#: what a rule may test: y above its limit; y or r not finite; a finite |y| beyond its limit; the
#: command or a new state not finite; the command beyond +-its limit
RULE_TESTS = ("force_above", "input_nonfinite", "input_implausible", "result_nonfinite", "command_beyond")


def safety_rules(limits) -> tuple[SafetyRule, ...]:
    """The rules of a spec's ``limits``, in the order they apply (see the module docstring); a
    rule whose limit is not set is absent."""
    rules = []
    if limits.force_max is not None:
        rules.append(SafetyRule("FORCE_LIMIT", "force_above", "flag", limits.force_max))
    rules.append(SafetyRule("NONFINITE_INPUT", "input_nonfinite", "discard"))
    if limits.force_valid_max is not None:
        rules.append(SafetyRule("IMPLAUSIBLE_INPUT", "input_implausible", "discard", limits.force_valid_max))
    rules.append(SafetyRule("NUMERIC", "result_nonfinite", "discard"))
    if limits.u_max is not None:
        rules.append(SafetyRule("SATURATED", "command_beyond", "clamp", limits.u_max))
    return tuple(rules)


@dataclass(frozen=True)
class ControllerModel:
    """One controller, lowered: what every backend prints or evaluates.

    ``initial_weights`` give xa(0) = w y0; ``initial_covariance`` the packed P(0) of the
    time-varying gain (empty otherwise). ``rules`` are the safety rules in order; ``u_max``,
    ``force_max`` and ``force_valid_max`` read their limits (None when the spec sets none). ``design`` is kept for the consumers that simulate the plant.
    """

    name: str
    numeric: Numeric
    order: int  # n: plant states (the augmented state has n + 1)
    program: Program
    time_varying: bool
    initial_weights: tuple[float, ...]
    initial_covariance: tuple[tuple[str, float], ...]
    faults: tuple[Bit, ...]
    rules: tuple[SafetyRule, ...]
    sample_time: float
    spec_sha256: str
    banner: dict
    design: object
    lifecycle: LifecycleModel | None = None  # the contact life cycle (hcsynth.lower.lifecycle), None without one

    @property
    def augmented(self) -> int:
        """States of the estimate: the design model's, the active state, two a modelled tone."""
        return len(self.program.state)

    def limit(self, test: str) -> float | None:
        """The limit of the rule testing ``test`` (None: no such rule)."""
        return next((r.limit for r in self.rules if r.test == test), None)

    @property
    def u_max(self) -> float | None:
        return self.limit("command_beyond")

    @property
    def force_max(self) -> float | None:
        return self.limit("force_above")

    @property
    def force_valid_max(self) -> float | None:
        return self.limit("input_implausible")


def initial_weights(d) -> tuple[float, ...]:
    """xa(0) = weights * y0.

    ``observer.initial_state: zero`` (the default): [1, 0, ..., 0]. ``rest``: the plant
    at rest at force y0 with U = 0: in observable canonical form A x = 0 with x1 = y0
    gives x(i+1) = a_i y0 (den = s^n + a1 s^(n-1) + ...), p = 0. For Kelvin-Boltzmann
    x2 = (Kv + 1/gamma) y0, far from the zero start's 0.
    """
    m = d.augmented
    w = [0.0] * m
    w[0] = 1.0
    if d.spec.observer.initial_state == "rest":  # the delay buffer starts empty: u = 0 before the start
        a = d.plant.den[1:]
        for i in range(1, d.plant.order):
            w[i] = float(a[i - 1])
    return tuple(w)


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _pole(p: complex) -> str:
    return _fmt(p.real) if p.imag == 0 else f"{_fmt(p.real)}{p.imag:+.6g}j"


def banner_facts(d, num: Numeric) -> dict:
    """The design's facts every generated file's banner shows."""
    spec = d.spec
    c, ob, lim = spec.contact, spec.observer, spec.limits
    params = ", ".join(f"{k} = {_fmt(v)}" for k, v in c.params.items())
    return {
        "version": __version__,
        "model": f"{c.model} ({params})" + (", damping x^(beta-1)" if c.damping_exponent != "beta" else ""),
        "force": _fmt(spec.force),
        "poles": ", ".join(_pole(p) for p in spec.poles),
        "observer": f"Qx = {_fmt(ob.Qx)}, Qp = {_fmt(ob.Qp)}, R = {_fmt(ob.R)}, gain = {ob.gain}"
                    + (f", P0 = {_fmt(ob.P0)}" if d.time_varying else ""),
        "ts": _fmt(spec.sample_time),
        "kv": _fmt(spec.velocity_damping),
        "limits": ("none (no saturation, no force fault)" if lim.u_max is None and lim.force_max is None else
                   f"u_max = {'none' if lim.u_max is None else _fmt(lim.u_max)}, "
                   f"force_max = {'none' if lim.force_max is None else _fmt(lim.force_max)}")
                  + ("" if lim.force_valid_max is None else f", force_valid_max = {_fmt(lim.force_valid_max)}"),
        "precision": num.name,
        "sha256": spec.generation_sha256(),
    }


def _check_range(d, num: Numeric, prog: Program, life: LifecycleModel | None) -> None:
    """Every constant the controller carries must be a normal number of its type (SpecError or
    DesignError naming the field): a float controller cannot hold u_max = 1e39 or 1e-320."""
    spec = d.spec
    named = [("limits.u_max", spec.limits.u_max), ("limits.force_max", spec.limits.force_max),
             ("limits.force_valid_max", spec.limits.force_valid_max),
             ("sample_time", spec.sample_time)]
    if d.time_varying:
        named.append(("observer.P0", spec.observer.P0))
    if spec.lifecycle is not None:
        named += [("lifecycle.contact_force", spec.lifecycle.contact_force),
                  ("lifecycle.approach_velocity", spec.lifecycle.approach_velocity)]
        if spec.lifecycle.loss_force > 0:
            named.append(("lifecycle.loss_force", spec.lifecycle.loss_force))
    for fld, v in named:
        why = None if v is None else num.problem(v)
        if why:
            raise SpecError(spec.source, fld, why, f"a value a {num.name} controller can hold (codegen.precision)")
    sched = prog.schedule
    values = [("a coefficient table", v) for tab in (sched.tables if sched else ()) for v in tab] + [
        ("the schedule", v) for v in ((sched.grid + sched.inv[:-1]) if sched else ())]
    for where, v in values:
        why = num.problem(v)
        if why:
            raise DesignError(spec.source, "operating_point.schedule",
                              f"{where} holds {v!r}, which cannot be a {num.name} constant: {why}")
    life_assigns = () if life is None else life.drive + life.velocity + life.engage
    for a in prog.assigns + prog.covariance + life_assigns:
        for t in a.terms:
            why = num.problem(t.coef)
            if why:
                raise DesignError(spec.source, "codegen.precision",
                                  f"the design's coefficient {t.coef!r} (in {a.target}) cannot be a {num.name} "
                                  f"constant: {why}")


def lower(d, precision: "str | Numeric | None" = None) -> ControllerModel:
    """Lower design ``d`` to a controller in ``precision`` (default: ``codegen.precision``).

    The precision is a property of the lowered controller, not of the spec: a float
    controller of a double spec carries the spec's own SHA-256.

    Parameters
    ----------
    d : Design
    precision : "double", "float" or a Numeric, optional

    Returns
    -------
    ControllerModel

    Examples
    --------
    >>> from hcsynth import design, load_spec, lower
    >>> model = lower(design(load_spec("examples/paper-hc-p5.yaml")), "float")
    >>> model.numeric.c_type, model.order, model.u_max, model.time_varying
    ('float', 2, 50.0, False)
    """
    num = numeric(precision or d.spec.precision)
    prog = scheduled_program(d) if d.scheduled else program(d)
    m = d.augmented
    cov = ()
    if d.time_varying:  # P(0): P0 on the plant and the active state, 0 on the known delay buffer
        cov = tuple((packed(i, j), d.P0_diag[i] if i == j else 0.0) for i in range(m) for j in range(i, m))
    lim = d.spec.limits
    life = lifecycle_model(d, initial_weights(d), prog)
    _check_range(d, num, prog, life)
    return ControllerModel(lifecycle=life, name=d.spec.name, numeric=num, order=d.order, program=prog, time_varying=d.time_varying,
                           initial_weights=initial_weights(d), initial_covariance=cov, faults=FAULTS,
                           rules=safety_rules(lim), sample_time=d.sample_time,
                           spec_sha256=d.spec.generation_sha256(), banner=banner_facts(d, num), design=d)
