"""The AOB sample as straight-line arithmetic (docs/method.md, "The straight-line step").

One sample k, in this order:

1. predict  xa_pred = Phi_a xa(k-1) + Gamma_a u(k-1)       (u: the command applied)
2. correct  xa(k)   = xa_pred + K (y(k) - C_a xa_pred)        (filter form)
3. control  u(k)    = Lr r(k) - [L 1] xa(k)

With ``design.reference_filter: plant_zero``, r(k) in 3. is the filtered reference
rf(k) = rf(k-1) + c (r(k) - rf(k-1)), computed from its lag behind r (:func:`_reference`).

:func:`program` turns a :class:`~hcsynth.control.design.Design` into a list of
assignments whose right-hand sides are sums of products, with every exactly-zero term
dropped and every unit factor folded away. Every backend evaluates or prints exactly
these assignments, each sum in the order of :func:`tree`, so the Python reference and
the compiled controllers agree bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ..errors import DesignError


@dataclass(frozen=True)
class Bit:
    """One named bit of a state word the controller reports (a fault bit, a life-cycle mode):
    its name (the suffix of its C macro and Eigen enumerator), its value and its meaning."""

    name: str
    bit: int
    text: str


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
class Schedule:
    """Gain scheduling (docs/method.md, "Gain scheduling"): before the step, each scheduling
    variable s (``variable``: xa0, the observer's force estimate, or r; the reference filter's
    coefficients are always on r) gives an index i and a fraction f on ``grid``: s <= grid[0]
    (or not finite): i = 0, f = 0; s >= grid[-1]: i = N - 1, f = 0; else i the last point with
    grid[i] <= s and f = (s - grid[i]) inv[i]. Each coefficient ``names[k]`` is then
    tables[k][i] + f deltas[k][i] at its variable ``on[k]``: piecewise linear between the
    designs, the end designs held outside."""

    variable: str
    grid: tuple[float, ...]
    inv: tuple[float, ...]  # 1 / (grid[i+1] - grid[i]); 0 for the last point
    names: tuple[str, ...]
    tables: tuple[tuple[float, ...], ...]
    deltas: tuple[tuple[float, ...], ...]  # tables[k][i+1] - tables[k][i]; 0 for the last point
    on: tuple[str, ...]  # the variable of each coefficient (xa0 or r)

    @property
    def variables(self) -> tuple[str, ...]:
        """The scheduling variables in use, the loop's first: one index search each."""
        return tuple(v for v in dict.fromkeys((self.variable, "r")) if v in self.on)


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
    with the same numbers as before (see hcsynth.backends.python.PythonController.step).
    """

    assigns: tuple[Assign, ...]
    state: tuple[str, ...]
    next_state: tuple[str, ...]
    command: str
    covariance: tuple[Assign, ...] = ()
    cov_state: tuple[str, ...] = ()
    cov_next: tuple[str, ...] = ()
    gains: tuple[str, ...] = ()
    schedule: Schedule | None = None
    ref_state: tuple[str, ...] = ()  # the reference filter's state: its lag rq and the last reference rp
    ref_next: tuple[str, ...] = ()  # the variables holding it after the sample
    ref_init: tuple[str, ...] = ()  # what init() sets each to: "zero", or "start" (the first force y0)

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


def packed(i: int, j: int) -> str:
    """The name of entry (i, j) of the packed upper triangle of P."""
    return f"P{min(i, j)}_{max(i, j)}"


def _reference(d, out: list) -> tuple[str, dict]:
    """The reference the control law reads: r, or r through the reference filter
    (docs/method.md, "The reference filter"): rf(k) = r(k) - q(k), with the lag
    q(k) = zeta (q(k-1) + r(k) - r(k-1)) behind the reference, zeta = 1 - c the sampled
    plant's zero (the same filter as rf(k) = rf(k-1) + c (r(k) - rf(k-1))). The state is the
    lag q and the last reference rp, not rf: on a held reference q decays with full relative
    precision and rf reaches r exactly, where rf + c (r - rf) stalls once c (r - rf) falls
    under half an ulp of rf (in float at 1 kHz, 0.4 mN short of 20 N for c = 2.6e-3).
    Returns its name and the Program fields of the filter's state (ref_state, ref_next, ref_init)."""
    if not d.reference_filter:
        return "r", {}
    (c,) = d.reference_filter
    out.append(Assign("rdr", _lin([(1.0, "r"), (-1.0, "rp")])))  # first: exactly 0 on a held reference
    out.append(Assign("rqs", _lin([(1.0, "rq"), (1.0, "rdr")])))
    out.append(Assign("rqn", _lin([(1.0 - c, "rqs")])))
    out.append(Assign("rfn", _lin([(1.0, "r"), (-1.0, "rqn")])))
    out.append(Assign("rpn", (Term(1.0, "r"),)))
    return "rfn", {"ref_state": ("rq", "rp"), "ref_next": ("rqn", "rpn"), "ref_init": ("zero", "start")}


FILTER_TARGETS = ("rdr", "rqs", "rqn", "rfn", "rpn")  # the reference filter's assignments (outside the loop)


def program(d) -> Program:
    """The straight-line sample of design ``d`` (steady-state or time-varying gain).

    Products with Phi_a are written in delta form, xa + ((Phi_a - I) xa + ...): at
    1 kHz Phi_a is within 1e-4 of I, and rounding Phi_a itself to float would move
    exp(-Kv Ts) - 1 by about 0.1 %; its delta keeps full relative precision.
    """
    n = d.order
    m = d.augmented  # n + 1, and two a tone of design.motion (their resonators after the active state)
    D, Gamma = d.Phi_a_minus_I, d.discrete.Gamma[:, 0]  # D = Phi_a - I
    # Without a delay buffer the active state enters where the command does (Phi_a's last
    # column is Gamma_a), so the two enter as one: w = p + u. With a buffer, p acts at the
    # plant input and u enters the buffer: they stay apart.
    folded = bool(np.array_equal(D[:n, n], Gamma))
    out: list[Assign] = []
    state = [f"xa{i}" for i in range(m)]
    next_state = [f"xn{i}" for i in range(m)]
    time_varying = d.time_varying

    def copy(target: str, i: int, delta_row, extra) -> bool:
        """A row that only moves a value (the delay buffer: b_i' = b_(i+1), b_d' = u) is written
        as the copy it is, never in delta form: b + (b' - b) need not round to b'."""
        full = np.array(delta_row, dtype=float)
        full[i] += 1.0
        entries = [(c, f"xa{j}") for j, c in enumerate(full) if c != 0.0] + [(c, v) for c, v in extra if c != 0.0]
        if len(entries) == 1 and entries[0][0] == 1.0:
            out.append(Assign(target, (Term(1.0, entries[0][1]),)))
            return True
        return False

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
                plus(f"T{i}_{k}", packed(i, k), ((D[i, l], packed(l, k)) for l in range(m)))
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
        if folded:
            out.append(Assign("w", _lin([(1.0, f"xa{n}"), (1.0, "u")])))
        out.append(Assign("e0", _lin([(1.0, "y"), (-1.0, "xa0")])))
        # the columns read as states: all but the active state's when it enters as w
        cols, cmd = ([j for j in range(m) if j != n], "w") if folded else (list(range(m)), "u")
        for i in range(m):
            if folded or not copy(f"xn{i}", i, Mv[i], [(ga[i], "u"), (K[i, 0], "e0")]):
                plus(f"xn{i}", f"xa{i}", [(Mv[i, j], f"xa{j}") for j in cols] + [(ga[i], cmd), (K[i, 0], "e0")])
        ref, filt = _reference(d, out)
        out.append(Assign("v", _lin([(d.Lr, ref)] + [(-c_x[j], f"xa{j}") for j in cols]
                                    + ([(-1.0, f"xa{n}")] if folded else []) + [(-c_e, "e0"), (-c_u, cmd)])))
        return Program(assigns=_prune(out, set(next_state) | set(filt.get("ref_next", ())) | {"v"}),
                       state=tuple(state), next_state=tuple(next_state), command="v", **filt)

    # Time-varying gain: 1. predict, x + ((Phi - I) x + Gamma (p + u)), the active state kept
    if folded:
        out.append(Assign("w", _lin([(1.0, f"xa{n}"), (1.0, "u")])))
    cols, cmd = (n, "w") if folded else (m, "u")
    pred = []
    for i in range(n):
        if folded or not copy(f"xp{i}", i, D[i], [(Gamma[i], "u")]):
            plus(f"xp{i}", f"xa{i}", [(D[i, j], f"xa{j}") for j in range(cols)] + [(Gamma[i], cmd)])
        pred.append(f"xp{i}")
    pred.append(f"xa{n}")
    # 2. correct with the innovation y - C_a xa_pred (C_a = [1 0 ... 0]: the first state is F)
    out.append(Assign("e", _lin([(1.0, "y"), (-1.0, pred[0])])))
    for i in range(m):
        out.append(Assign(f"xn{i}", _lin([(1.0, pred[i]), (1.0, f"K{i}", "e")])))
    # 3. control: Lr r - [L 1] xa
    L = d.L_aug[0]
    ref, filt = _reference(d, out)
    out.append(Assign("v", _lin([(d.Lr, ref)] + [(-L[i], f"xn{i}") for i in range(m)])))
    pairs = [(i, j) for i in range(m) for j in range(i, m)]
    cov_next = tuple(f"Pn{i}_{j}" for i, j in pairs)
    gains = tuple(f"K{i}" for i in range(m))
    return Program(assigns=_prune(out, set(next_state) | set(filt.get("ref_next", ())) | {"v"}), state=tuple(state),
                   next_state=tuple(next_state), command="v", **filt,
                   covariance=_prune(cov, set(cov_next) | set(gains)),
                   cov_state=tuple(packed(i, j) for i, j in pairs), cov_next=cov_next, gains=gains)


def scheduled_program(d) -> Program:
    """The program of a gain-scheduled design: the programs of its grid designs, which have
    one structure (the plants share their denominator, so only coefficients differ), merged;
    a coefficient equal at every point stays a constant, the others become the variables
    ``sc{k}`` the :class:`Schedule` interpolates."""
    progs = [program(g) for g in d.schedule]
    first = progs[0]
    shape = [(a.target, a.recip, tuple((t.a, t.b) for t in a.terms)) for a in first.assigns]
    for g, p in zip(d.schedule[1:], progs[1:]):
        if [(a.target, a.recip, tuple((t.a, t.b) for t in a.terms)) for a in p.assigns] != shape:
            raise DesignError(d.spec.source, "operating_point.schedule",
                              f"the design at {g.spec.force:g} N has another structure than at "
                              f"{d.schedule[0].spec.force:g} N (a coefficient exactly zero at one force only)")
    loop_var = "xa0" if d.spec.schedule_on == "estimate" else "r"
    filtered = set(FILTER_TARGETS)  # the reference filter sits outside the loop: its coefficient follows r
    names, tables, on, assigns = [], [], [], []
    known: dict = {}  # a table met before (the same coefficient in two sums, on one variable): its variable
    for k, a in enumerate(first.assigns):
        var = "r" if a.target in filtered else loop_var
        terms = []
        for j, t in enumerate(a.terms):
            vals = tuple(p.assigns[k].terms[j].coef for p in progs)
            if all(v == vals[0] for v in vals):
                terms.append(t)
                continue
            name = known.get((vals, var))
            if name is None:
                name = known[(vals, var)] = f"sc{len(names)}"
                names.append(name)
                tables.append(vals)
                on.append(var)
            if t.b is not None:
                raise ValueError("a scheduled product of two variables")  # only in eq. 35, refused before
            terms.append(Term(1.0, name, t.a))
        assigns.append(Assign(a.target, tuple(terms), a.recip))
    if not names:  # the law's linearization does not depend on the force (Kelvin-Boltzmann): one controller
        return first
    grid = tuple(g.spec.force for g in d.schedule)
    inv = tuple(1.0 / (grid[i + 1] - grid[i]) for i in range(len(grid) - 1)) + (0.0,)
    deltas = tuple(tuple(t[i + 1] - t[i] for i in range(len(t) - 1)) + (0.0,) for t in tables)
    sched = Schedule(variable=loop_var, grid=grid, inv=inv, names=tuple(names), tables=tuple(tables),
                     deltas=tuple(deltas), on=tuple(on))
    return Program(assigns=tuple(assigns), state=first.state, next_state=first.next_state, command=first.command,
                   schedule=sched, ref_state=first.ref_state, ref_next=first.ref_next, ref_init=first.ref_init)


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


def tree(terms: tuple) -> tuple:
    """The order in which a sum is formed: a balanced binary tree, left half first.

    ((t0 + t1) + t2) + (t3 + t4) for five terms: the depth, and with it the latency of
    the sum, grows as log2 of its length. The C printer parenthesizes exactly this tree.
    """
    if len(terms) == 1:
        return terms[0]
    mid = (len(terms) + 1) // 2
    return (tree(terms[:mid]), tree(terms[mid:]))
