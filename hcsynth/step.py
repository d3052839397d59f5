"""The AOB sample (method.md sec. 5) as straight-line arithmetic, and the Python reference.

One sample k, in this order:

1. predict  xa_pred = Phi_a xa(k-1) + Gamma_a u(k-1)       (u: the command applied)
2. correct  xa(k)   = xa_pred + K (y(k) - C_a xa_pred)        (filter form)
3. control  u(k)    = Lr r(k) - [L 1] xa(k)

:func:`program` turns a :class:`~hcsynth.design.Design` into a list of assignments
whose right-hand sides are sums of products, with every exactly-zero term dropped
and every unit factor folded away. The generated C prints exactly these
assignments, and :class:`ReferenceController` evaluates exactly these assignments
in the same order, in IEEE double or (emulated with numpy.float32) single
precision, so the Python reference and the compiled controller agree bit for bit.

Safety rules, shared with the generated code (issue #3):

- a non-finite y or r never reaches the state: the step returns the last command
  and sets ``FAULT_NONFINITE_INPUT``;
- y above ``limits.force_max`` sets ``FAULT_FORCE_LIMIT`` (the step still runs);
- with ``limits.u_max`` the command is saturated and ``FAULT_SATURATED`` set; the
  observer predicts with the command actually applied, so the active state does
  not wind up;
- a non-finite result (overflow from huge inputs) is discarded: the state is kept,
  the last command returned and ``FAULT_NUMERIC`` set.

The sample is computed first and checked once (inputs, command and new state
together); only when that check fails is the cause sorted out, so the common path
has a single branch for all of it.

Fault bits are sticky from ``init`` on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

FAULT_NONFINITE_INPUT = 1
FAULT_FORCE_LIMIT = 2
FAULT_SATURATED = 4
FAULT_NUMERIC = 8
FAULT_BITS = (
    ("NONFINITE_INPUT", FAULT_NONFINITE_INPUT, "y or r was NaN or infinite: sample ignored, last command returned"),
    ("FORCE_LIMIT", FAULT_FORCE_LIMIT, "measured force above limits.force_max"),
    ("SATURATED", FAULT_SATURATED, "command clamped to +-limits.u_max"),
    ("NUMERIC", FAULT_NUMERIC, "non-finite result discarded: state kept, last command returned"),
)


@dataclass(frozen=True)
class Term:
    """coef * a * b; ``a`` and ``b`` are variable names or None (a constant term)."""

    coef: float
    a: str | None = None
    b: str | None = None


@dataclass(frozen=True)
class Assign:
    """target = sum of terms (left to right), or target = 1 / terms[0].a when ``recip``."""

    target: str
    terms: tuple[Term, ...]
    recip: bool = False


@dataclass(frozen=True)
class Program:
    """Straight-line arithmetic of one sample.

    ``state`` lists the augmented estimate ``xa{i}`` and ``next_state`` the
    variables holding it after the sample; ``command`` is the unsaturated command.
    Inputs are ``y`` and ``r``; ``u`` is the last applied command.

    With the time-varying gain, ``covariance`` is eq. 35 on its own: from the packed
    covariance ``cov_state`` (``P{i}_{j}``) it computes the gain ``gains``
    (``K{i}``, read by ``assigns``) and the next covariance ``cov_next``. It does not
    depend on the measurements, and reaches an exact floating-point fixed point after a
    few thousand samples; from then on the step uses the stored gain and skips it,
    with the same numbers as before (see ReferenceController.step).
    """

    assigns: tuple[Assign, ...]
    state: tuple[str, ...]
    next_state: tuple[str, ...]
    command: str
    covariance: tuple[Assign, ...] = ()
    cov_state: tuple[str, ...] = ()
    cov_next: tuple[str, ...] = ()
    gains: tuple[str, ...] = ()

    def operation_count(self) -> dict:
        """Multiplies, adds (and subtracts) and divides of one sample (eq. 35 included)."""
        mul = add = div = 0
        for a in self.assigns + self.covariance:
            if a.recip:
                div += 1
                continue
            for t in a.terms:
                mul += (t.coef not in (1.0, -1.0)) + (t.a is not None and t.b is not None)
            add += len(a.terms) - 1
            add += a.terms[0].coef == -1.0 and len(a.terms) == 1  # a lone negation counts as one
        return {"mul": mul, "add": add, "div": div}


def _lin(pairs) -> tuple[Term, ...]:
    """Terms from (coef, a[, b]) tuples, dropping exact zeros."""
    out = []
    for p in pairs:
        coef, a, b = (tuple(p) + (None, None))[:3]
        if coef != 0.0:
            out.append(Term(float(coef), a, b))
    return tuple(out)


def _tri(i: int, j: int) -> str:
    return f"P{min(i, j)}_{max(i, j)}"


def program(d) -> Program:
    """The straight-line sample of design ``d`` (steady-state or time-varying gain).

    Products with Phi_a are written in delta form, xa + ((Phi_a - I) xa + ...): at
    1 kHz Phi_a is within 1e-4 of I, and rounding Phi_a itself to float would move
    exp(-Kv Ts) - 1 by about 0.1 %; its delta keeps full relative precision.
    """
    n = d.order
    m = n + 1
    D, Gamma = d.Phi_a_minus_I, d.discrete.Gamma[:, 0]  # D = Phi_a - I
    out: list[Assign] = []
    state = [f"xa{i}" for i in range(m)]
    next_state = [f"xn{i}" for i in range(m)]
    time_varying = d.spec.observer.gain == "time_varying"

    def plus(target: str, base: str, pairs) -> None:
        """target = base + (sum of pairs), the sum formed first."""
        terms = _lin(pairs)
        if len(terms) <= 1:
            out.append(Assign(target, (Term(1.0, base),) + terms))
        else:
            out.append(Assign(f"d{target}", terms))
            out.append(Assign(target, (Term(1.0, base), Term(1.0, f"d{target}"))))

    main = out
    cov: list[Assign] = []
    if time_varying:  # eq. 35 on the packed upper triangle of P, before the correction
        out = cov
        for i in range(m):  # T = Phi_a P = P + D P
            for k in range(m):
                plus(f"T{i}_{k}", _tri(i, k), ((D[i, l], _tri(l, k)) for l in range(m)))
        for i in range(m):  # P1 = T Phi_a' + Q = T + T D' + Q  (upper triangle)
            for j in range(i, m):
                plus(f"S{i}_{j}", f"T{i}_{j}", [(D[j, l], f"T{i}_{l}") for l in range(m)] + [(d.Q[i, j], None)])
        out.append(Assign("den", _lin([(1.0, "S0_0"), (d.R, None)])))
        out.append(Assign("den_inv", (Term(1.0, "den"),), recip=True))
        for i in range(m):
            out.append(Assign(f"K{i}", _lin([(1.0, f"S0_{i}", "den_inv")])))
        for i in range(m):  # P = P1 - K C_a P1
            for j in range(i, m):
                out.append(Assign(f"Pn{i}_{j}", _lin([(1.0, f"S{i}_{j}"), (-1.0, f"K{i}", f"S0_{j}")])))
        out = main

    if not time_varying:
        # Steady-state gain: predict, correct and control folded into one step from the old
        # state (one_step), so that xa(k) and u(k) are each one short sum of (xa(k-1),
        # u(k-1), y, r): the same numbers as predict -> innovation -> correction -> control,
        # with a loop-carried chain of one multiply and a tree of adds instead of four
        # dependent stages.
        # The measurement enters as e0 = y - xa0, the innovation before the prediction: y and
        # xa0 are close, so their difference is exact, and no large terms cancel in float.
        # The active state's column of Mv equals ga, so p and u enter as w = p + u; and
        # [L 1] (I + Mv) has 1 + [L 1] ga there: -c p - c_u u = -p - c_u w.
        K = d.kalman_gain
        Mv, ga, c_x, c_u, c_e = one_step(d)
        out.append(Assign("w", _lin([(1.0, f"xa{n}"), (1.0, "u")])))
        out.append(Assign("e0", _lin([(1.0, "y"), (-1.0, "xa0")])))
        for i in range(m):
            plus(f"xn{i}", f"xa{i}", [(Mv[i, j], f"xa{j}") for j in range(n)] + [(ga[i], "w"), (K[i, 0], "e0")])
        out.append(Assign("v", _lin([(d.Lr, "r")] + [(-c_x[j], f"xa{j}") for j in range(n)]
                                    + [(-1.0, f"xa{n}"), (-c_e, "e0"), (-c_u, "w")])))
        return Program(assigns=_prune(out, set(next_state) | {"v"}), state=tuple(state),
                       next_state=tuple(next_state), command="v")

    # Time-varying gain: 1. predict, x + ((Phi - I) x + Gamma (p + u)), the active state kept
    out.append(Assign("w", _lin([(1.0, f"xa{n}"), (1.0, "u")])))
    pred = []
    for i in range(n):
        plus(f"xp{i}", f"xa{i}", [(D[i, j], f"xa{j}") for j in range(n)] + [(Gamma[i], "w")])
        pred.append(f"xp{i}")
    pred.append(f"xa{n}")
    # 2. correct with the innovation y - C_a xa_pred (C_a = [1 0 ... 0]: the first state is F)
    out.append(Assign("e", _lin([(1.0, "y"), (-1.0, pred[0])])))
    for i in range(m):
        out.append(Assign(f"xn{i}", _lin([(1.0, pred[i]), (1.0, f"K{i}", "e")])))
    # 3. control: Lr r - [L 1] xa
    L = d.L_aug[0]
    out.append(Assign("v", _lin([(d.Lr, "r")] + [(-L[i], f"xn{i}") for i in range(m)])))
    packed = [(i, j) for i in range(m) for j in range(i, m)]
    cov_next = tuple(f"Pn{i}_{j}" for i, j in packed)
    gains = tuple(f"K{i}" for i in range(m))
    return Program(assigns=_prune(out, set(next_state) | {"v"}), state=tuple(state),
                   next_state=tuple(next_state), command="v",
                   covariance=_prune(cov, set(cov_next) | set(gains)),
                   cov_state=tuple(_tri(i, j) for i, j in packed), cov_next=cov_next, gains=gains)


def one_step(d):
    """The steady-state step from the old state (see :func:`program`).

    With e0 = y - xa0:  xa(k) = xa + (Mv xa + ga u + K e0),  u(k) = Lr r - c_x xa - c_u u - c_e e0,
    Mv = (Phi_a - I) - K C_a (Phi_a - I), ga = (I - K C_a) Gamma_a, c_x = [L 1] (I + Mv),
    c_u = [L 1] ga, c_e = [L 1] K. Returns (Mv, ga, c_x, c_u, c_e).
    """
    K = d.kalman_gain
    D = d.Phi_a_minus_I
    Mv = D - K @ (d.C_a @ D)
    ga = (d.Gamma_a - K * d.Gamma_a[0, 0])[:, 0]
    La = d.L_aug
    c_x = (La + La @ Mv)[0]
    return Mv, ga, c_x, float((La @ ga[:, None])[0, 0]), float((La @ K)[0, 0])


def _prune(assigns: list[Assign], outputs: set[str]) -> tuple[Assign, ...]:
    """Drop assignments nothing reads (e.g. T entries met only by zero entries of Phi_a - I)."""
    live = set(outputs)
    kept = []
    for a in reversed(assigns):
        if a.target in live:
            kept.append(a)
            live.update(v for t in a.terms for v in (t.a, t.b) if v is not None)
    return tuple(reversed(kept))


def initial_weights(d) -> tuple[float, ...]:
    """xa(0) = weights * y0.

    ``observer.initial_state: zero`` (the default, method.md sec. 5): [1, 0, ..., 0].
    ``rest``: the plant at rest at force y0 with U = 0: in observable canonical form
    A x = 0 with x1 = y0 gives x(i+1) = a_i y0 (den = s^n + a1 s^(n-1) + ...), p = 0. For
    Kelvin-Boltzmann x2 = (Kv + 1/gamma) y0, far from the zero start's 0.
    """
    m = d.order + 1
    w = [0.0] * m
    w[0] = 1.0
    if d.spec.observer.initial_state == "rest":
        a = d.plant.den[1:]
        for i in range(1, d.order):
            w[i] = float(a[i - 1])
    return tuple(w)


def initial_state(d, y0: float) -> dict:
    """xa(0) = initial_weights(d) * y0 (method.md sec. 5; [y0, 0, ..., 0] by default)."""
    return {f"xa{i}": w * y0 for i, w in enumerate(initial_weights(d))}


def initial_covariance(d) -> dict:
    """P(0) = P0 I, packed (time-varying gain; empty otherwise)."""
    if d.spec.observer.gain != "time_varying":
        return {}
    m = d.order + 1
    return {_tri(i, j): d.spec.observer.P0 if i == j else 0.0 for i in range(m) for j in range(i, m)}


class ReferenceController:
    """The Python reference of the generated controller: same arithmetic, same order.

    Parameters
    ----------
    d : Design
    precision : "double" or "float" (default: the spec's ``codegen.precision``).
    """

    def __init__(self, d, precision: str | None = None):
        self.design = d
        self.precision = precision or d.spec.precision
        self.prog = program(d)
        self._real = np.float32 if self.precision == "float" else float
        real = self._real
        self._code = compile_program(self.prog, real)
        self._cov_code = compile_program(dataclasses.replace(self.prog, assigns=self.prog.covariance), real)
        lim = d.spec.limits
        self.u_max = None if lim.u_max is None else real(lim.u_max)
        self.force_max = None if lim.force_max is None else real(lim.force_max)
        self.state: dict = {}
        self.P: dict = {}
        self.K: dict = {}
        self.gain_frozen = False
        self.u = real(0.0)
        self.faults = 0

    def init(self, y0: float) -> None:
        real = self._real
        y0 = real(y0)
        self.faults = 0
        if not _finite(y0):
            y0 = real(0.0)
            self.faults = FAULT_NONFINITE_INPUT
        # xa(0) = w y0 in the controller's precision, as the generated init computes it
        self.state = {f"xa{i}": (y0 if w == 1.0 else real(w) * y0)
                      for i, w in enumerate(initial_weights(self.design))}
        self.P = {k: real(v) for k, v in initial_covariance(self.design).items()}
        self.K = {k: real(0.0) for k in self.prog.gains}
        self.gain_frozen = False
        self.u = real(0.0)

    def _evaluate(self, env: dict) -> None:
        evaluate(self._code, env, self._real)

    def _covariance(self) -> tuple[dict, dict]:
        """(gain, next covariance) of eq. 35; the stored ones once P is at its fixed point."""
        if self.gain_frozen or not self.prog.covariance:
            return dict(self.K), dict(self.P)
        env = dict(self.P)
        with np.errstate(all="ignore"):
            evaluate(self._cov_code, env, self._real)
        return ({k: env[k] for k in self.prog.gains},
                {k: env[n] for k, n in zip(self.prog.cov_state, self.prog.cov_next)})

    def step(self, y: float, r: float) -> float:
        """One sample: returns the command u(k) (never NaN or Inf)."""
        real = self._real
        y, r = real(y), real(r)
        gain, P_next = self._covariance()
        env = dict(self.state)
        env.update(gain)
        env["y"], env["r"], env["u"] = y, r, self.u
        with np.errstate(all="ignore"):
            self._evaluate(env)
        v = env[self.prog.command]
        nxt = [env[k] for k in self.prog.next_state]
        inputs_ok = _finite(y) and _finite(r)
        if not (inputs_ok and _finite(v) and all(_finite(x) for x in nxt)):  # one check, then sort out
            if not inputs_ok:
                self.faults |= FAULT_NONFINITE_INPUT
            else:
                if self.force_max is not None and y > self.force_max:
                    self.faults |= FAULT_FORCE_LIMIT
                self.faults |= FAULT_NUMERIC
            return self.u
        if self.force_max is not None and y > self.force_max:
            self.faults |= FAULT_FORCE_LIMIT
        if self.u_max is not None:
            if v > self.u_max:
                v = self.u_max
                self.faults |= FAULT_SATURATED
            elif v < -self.u_max:
                v = -self.u_max
                self.faults |= FAULT_SATURATED
        for k, x in zip(self.prog.state, nxt):
            self.state[k] = x
        if self.prog.covariance:  # an exact fixed point of eq. 35 freezes the gain
            self.gain_frozen = self.gain_frozen or all(P_next[k] == self.P[k] for k in self.P)
            self.P, self.K = P_next, gain
        self.u = v
        return v

    @property
    def active_state(self) -> float:
        """The active state p (last component of the augmented estimate)."""
        return float(self.state[f"xa{self.design.order}"])

    def estimate(self) -> np.ndarray:
        return np.array([float(self.state[f"xa{i}"]) for i in range(self.design.order + 1)])


def tree(terms: tuple) -> tuple:
    """The order in which a sum is formed: a balanced binary tree, left half first.

    ((t0 + t1) + t2) + (t3 + t4) for five terms: the depth, and with it the latency of
    the sum, grows as log2 of its length. The C printer parenthesizes exactly this tree.
    """
    if len(terms) == 1:
        return terms[0]
    mid = (len(terms) + 1) // 2
    return (tree(terms[:mid]), tree(terms[mid:]))


def compile_program(prog: Program, real) -> list:
    """The assignments as (target, recip, tree of leaves) for :func:`evaluate`.

    A leaf is (coefficient, unit, a, b): its value is coefficient * a * b, with the
    multiply by a unit coefficient (+-1) folded into a sign.
    """
    def leaf(t: Term):
        return ("L", real(t.coef), abs(t.coef) == 1.0, t.a, t.b)

    def build(node):
        if isinstance(node, Term):
            return leaf(node)
        return ("+", build(node[0]), build(node[1]))

    return [(a.target, a.recip, a.terms[0].a if a.recip else build(tree(a.terms))) for a in prog.assigns]


def _value(node, env):
    if node[0] == "+":
        return _value(node[1], env) + _value(node[2], env)
    _, c, unit, a, b = node
    if a is None:
        return c
    val = env[a] if unit else c * env[a]
    if unit and c < 0:
        val = -val
    return val if b is None else val * env[b]


def evaluate(code: list, env: dict, real=float) -> None:
    """Run the straight-line program on ``env`` (scalars, or numpy arrays for a batch).

    Every sum is formed in the order of :func:`tree`, exactly as the C printer
    parenthesizes it, so scalar evaluation agrees with the compiled C bit for bit, and
    so does each element of a batch.
    """
    one = real(1.0)
    for target, recip, node in code:
        env[target] = one / env[node] if recip else _value(node, env)


def _finite(v) -> bool:
    return math.isfinite(float(v))
