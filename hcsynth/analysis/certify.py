"""Certified robust stability over the uncertainty box (docs/method.md, "Certification").

The box is the spec's ``uncertainty:`` block read as ranges: a uniform's [low, high], a
normal or lognormal truncated at ``uncertainty.certify_sigma`` standard deviations, a
choice's values and a population's members one by one, the robot's velocity damping and
delay as their values, and the set-points ``uncertainty.reference.final``. Every point of it
is a frozen true loop: the tissue linearized at the set-point, on the true axis with the true
robot gain and delay, closed by the designed controller (the loop every margin of the tool
analyses). ``certify`` decides whether every such loop is Schur-stable.

The method, for an algebraic contact law (elastic, Kelvin-Voigt, Hunt-Crossley: the laws with
an ``enclosure``): the sampled plant is
``g (lambda_tilde N_l(z) + K_tilde N_K(z)) / Den(z)`` with N_l, N_K and Den fixed by the axis
(velocity damping) and the sample time, so for a fixed velocity damping and delay the closed
loop's characteristic polynomial, in delta form (z = 1 + delta), is affine in
(a, b) = (g lambda_tilde, g K_tilde):

    Q(delta) = Den Dd (1 + delta)^d + a N_l Dn + b N_K Dn

(D(z) = Dn/Dd the compensator), monic of a fixed degree. A box of physical parameters maps
into a convex polygon of (a, b): interval arithmetic with outward rounding encloses
(lambda_tilde, K_tilde) in a rectangle R, and the gains [g_lo, g_hi] scale it from the origin,
so every loop of the box lies in the convex hull of g_lo R and g_hi R (formed exactly). Over
that polygon the family is a polytope of polynomials, and by the zero-exclusion principle all
of it is Schur-stable if (1) 0 is outside its value set Q(e^{j theta} - 1) for every theta in
[0, pi] and (2) one member is stable. (1) is checked on a cover of [0, pi] by intervals, on
each of which the value set (the polygon spanned by the vertices' polynomials at the
interval's centre) moved by a bound on the polynomials' derivative times the half width, plus
a bound on every rounding, stays away from 0; (2) by the argument
principle on that same cover: the winding of one corner polynomial around 0, summed from
the cover's endpoints (each step's change of argument is below pi since its disc excludes
0), equals the degree. Polynomial coefficients are formed exactly (rational arithmetic) from
the double matrices of the controller and the axis's ZOH; a relative slack of SLACK covers
their rounding to double and that of the ZOH itself. A box that cannot be proved is split
(its widest side, in the box's own units) down to 1/resolution of the full box; a point is
refuted when the eigenvalues of its closed loop put a pole beyond 1 + REFUTE_MARGIN.

A scheduled controller frozen at a force inside grid cell i has coefficients t + f d, affine
in the fraction f the controller computes: its program evaluated in exact arithmetic over
polynomials in f gives Q's coefficients as polynomials in f, and a box (split at the grid's
forces) adds to every value's distance the bound sum_j j |q_kj| rho^k on |dQ/df| times the
half width of its fraction interval.

Laws with a force lag and a velocity-damping range are not covered by the proof (the plant's
denominator depends on them): for them certify searches the box's corners and centre for a
counterexample and says what was left unproved.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..control.margins import compensator_delta, horner
from ..distributions import FAMILIES
from ..errors import SpecError
from ..numerics import Interval, exact_array, exact_charpoly, zoh
from ..physics.laws import LAWS, Contact
from .schedule import _double_model, program_compensator, split_compensator
from .true_loop import Samples, linear_analysis, loop_spec

U = 2.0 ** -53
SLACK = 1e-12  # relative: the double ZOH and matrices and the coefficients' rounding to double
REFUTE_MARGIN = 1e-9  # a counterexample's spectral radius exceeds 1 by at least this
COVER_START = 64  # theta intervals of the first cover of [0, pi]
COVER_BUDGET = 400_000  # theta intervals evaluated for one polygon before it is given up
MIN_THETA = 1e-13  # an interval narrower than this that still is not excluded: not proved
DEFAULT_RESOLUTION = 64  # boxes are split down to 1/64 of the full box in every dimension
BOX_BUDGET = 20_000  # boxes examined in one certification (the rest: inconclusive)
MAX_CASES = 4096  # combinations of the discrete values (delays, velocity dampings, members, choices)


@dataclass(frozen=True)
class Range:
    """One uncertain quantity as certified: [lo, hi] (lo == hi: a point) or a set of values."""

    name: str
    lo: float
    hi: float
    values: tuple = ()

    def as_json(self):
        return {"values": list(self.values)} if self.values else {"low": self.lo, "high": self.hi}


@dataclass
class Certificate:
    """What certify found (docs/api.md, ``hcsynth certify --json``)."""

    verdict: str  # proved | refuted | inconclusive
    box: dict
    certify_sigma: float
    counterexample: dict | None
    worst: dict
    method: list
    unproved: list  # sub-boxes left: {case, box, volume_fraction}
    unproved_fraction: float
    boxes: int
    points: int
    elapsed_s: float
    resolution: int
    reasons: list = field(default_factory=list)


def _range(dist, name: str, sigmas: float) -> Range:
    if dist.kind == "fixed":
        return Range(name, dist.a, dist.a)
    if dist.kind == "choice":
        return Range(name, min(dist.values), max(dist.values), tuple(sorted(set(float(v) for v in dist.values))))
    lo, hi = FAMILIES[dist.kind].certified_range(dist.a, dist.b, sigmas)
    return Range(name, lo, hi)


def box_of(spec) -> tuple[list[Range], list]:
    """The certified box of a spec's uncertainty block: the continuous and discrete ranges,
    and the tissues (one Contact template per population member, or the parametric law)."""
    unc = spec.uncertainty
    if unc is None:
        raise ValueError("no uncertainty block")
    k = unc.certify_sigma
    ranges = [_range(unc.tissue[p], f"tissue.{p}", k) for p in unc.tissue]
    ranges += [_range(unc.gain, "robot_gain", k), _range(unc.velocity_damping, "velocity_damping", k),
               _range(unc.delay_samples, "delay_samples", k), _range(unc.final, "force_n", k)]
    tissues = list(unc.population) if unc.population else [unc.tissue_model]
    return ranges, tissues


# ---- exact polynomials (lowest power first, fractions) ----

def _pmul(p, q):
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        if a:
            for j, b in enumerate(q):
                out[i + j] += a * b
    return out


def _padd(p, q):
    n = max(len(p), len(q))
    return [(p[i] if i < len(p) else 0) + (q[i] if i < len(q) else 0) for i in range(n)]


def _charpoly_low(A) -> list:
    return exact_charpoly(A)[::-1]


class FPoly:
    """An exact polynomial in the schedule's interpolation fraction f (fractions, lowest power
    first), with the + and * the controller program and Berkowitz's algorithm need."""

    __slots__ = ("c",)

    def __init__(self, c):
        self.c = [Fraction(v) if not isinstance(v, Fraction) else v for v in c] or [Fraction(0)]

    @staticmethod
    def of(v) -> "FPoly":
        return v if isinstance(v, FPoly) else FPoly([Fraction(float(v)) if isinstance(v, float) else Fraction(v)])

    def __add__(self, o):
        return FPoly(_padd(self.c, FPoly.of(o).c))

    __radd__ = __add__

    def __neg__(self):
        return FPoly([-v for v in self.c])

    def __sub__(self, o):
        return self + (-FPoly.of(o))

    def __rsub__(self, o):
        return FPoly.of(o) + (-self)

    def __mul__(self, o):
        return FPoly(_pmul(self.c, FPoly.of(o).c))

    __rmul__ = __mul__

    def at(self, f: Fraction) -> Fraction:
        v = Fraction(0)
        for c in reversed(self.c):
            v = v * f + c
        return v


def _matmul(A, B):
    return np.array([[sum((A[i][k] * B[k][j] for k in range(len(B))), Fraction(0)) for j in range(len(B[0]))]
                     for i in range(len(A))], dtype=object)


def _polynomials(Md, K, La, velocity_damping: float, delay: int, ts: float) -> tuple[list, list, list]:
    """(P0, P_lambda, P_K) of a compensator in delta form (Md = M - I, K, La: exact entries,
    fractions or FPoly) on an axis of ``velocity_damping`` with ``delay`` samples."""
    m = Md.shape[0]
    I_m = np.array([[Fraction(int(i == j)) for j in range(m)] for i in range(m)], dtype=object)
    Dd = _charpoly_low(Md)
    lak = _matmul(La, K)[0, 0]
    Dn = _padd(_padd(_charpoly_low(Md - _matmul(K, _matmul(La, Md + I_m))), [-c for c in Dd]), [lak * c for c in Dd])
    A = np.array([[0.0, 1.0], [0.0, -float(velocity_damping)]])
    _, Gamma, Dp = zoh(A, np.array([[0.0], [1.0]]), ts)
    Dp, G = exact_array(Dp), exact_array(Gamma)
    Den = _charpoly_low(Dp)
    n_of = {}
    for name, c in (("K", [1.0, 0.0]), ("lambda", [0.0, 1.0])):
        cc = exact_array(np.array([c]))
        n_of[name] = _padd(_charpoly_low(Dp - G @ cc), [-v for v in Den])
    zd = [Fraction(1)]
    for _ in range(int(delay)):
        zd = _pmul(zd, [Fraction(1), Fraction(1)])
    P0 = _pmul(_pmul(Den, Dd), zd)
    return P0, _pmul(n_of["lambda"], Dn), _pmul(n_of["K"], Dn)


def loop_polynomials(d, velocity_damping: float, delay: int) -> tuple[list, list, list]:
    """(P0, P_lambda, P_K): Q = P0 + g lambda_tilde P_lambda + g K_tilde P_K, the delta-form
    characteristic polynomial of the frozen loop of an unscheduled controller with ``delay``
    samples on an axis of ``velocity_damping`` (lowest power first, exact fractions of the
    double matrices)."""
    ref = d.loop()
    Md = exact_array(ref.M_minus_I if ref.M_minus_I is not None else
                     compensator_delta(d.Phi_a_minus_I, d.Gamma_a, d.C_a, d.L_aug, d.kalman_gain))
    return _polynomials(Md, exact_array(ref.K), exact_array(ref.La), velocity_damping, delay, d.sample_time)


def scheduled_polynomials(d, cell: int, velocity_damping: float, delay: int) -> tuple[list, list, list]:
    """The same for a scheduled controller frozen inside grid cell ``cell`` (its coefficients
    tables[k][cell] + f deltas[k][cell]): coefficients polynomials in f (FPoly), the program
    evaluated in exact arithmetic on the lowered controller's double tables (the last cell:
    the end design, f = 0)."""
    model = _double_model(d)
    prog = model.program
    sc = prog.schedule
    if any(a.recip for a in prog.assigns):
        raise ValueError("a program with reciprocals")
    f = FPoly([0, 1])
    coeffs = {name: FPoly([tab[cell]]) + FPoly([dl[cell]]) * f for name, tab, dl in zip(sc.names, sc.tables, sc.deltas)}
    cols = program_compensator(prog, coeffs, lambda v: FPoly([v]))  # as frozen_compensator, exactly
    T = np.array([[FPoly.of(v) for v in col] for col in cols], dtype=object).T
    M, K, La = split_compensator(T, FPoly([0]), FPoly([-1]))
    I_m = np.array([[FPoly([int(i == j)]) for j in range(M.shape[0])] for i in range(M.shape[0])], dtype=object)
    return _polynomials(M - I_m, K, La, velocity_damping, delay, d.sample_time)


# ---- zero exclusion over a polygon of (a, b) ----

def _horner(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Polynomials ``c`` (V, n+1, lowest power first) at points ``x`` (W,), for every row: the
    margins' evaluator (its result real for real ``x``)."""
    out = horner(c[:, ::-1], np.broadcast_to(x, (c.shape[0],) + x.shape))
    return out if np.iscomplexobj(x) else out.real


def _hull_distance(v: np.ndarray) -> np.ndarray:
    """Distance from 0 to the convex polygon with vertices v[0..k-1] (in order around it; k = 1:
    a point, 2: a segment), per column."""
    k = v.shape[0]
    if k == 1:
        return np.abs(v[0])
    dist = np.full(v.shape[1], np.inf)
    cross = []
    for i in range(k if k > 2 else 1):
        a, b = v[i], v[(i + 1) % k]
        e = b - a
        ee = (e.real ** 2 + e.imag ** 2)
        t = np.clip(np.where(ee > 0, -(a.real * e.real + a.imag * e.imag) / np.where(ee > 0, ee, 1.0), 0.0), 0.0, 1.0)
        dist = np.minimum(dist, np.abs(a + t * e))
        cross.append(e.real * (-a.imag) - e.imag * (-a.real))
    if k < 3:
        return dist
    cross = np.array(cross)
    inside = (np.all(cross > 0, axis=0) | np.all(cross < 0, axis=0))
    return np.where(inside, 0.0, dist)


def exclusion(corners, fder: np.ndarray | None = None, hf: float = 0.0) -> tuple[bool, str]:
    """Whether every polynomial of the polytope spanned by ``corners`` (k delta-form
    polynomials, lowest power first, the images of a convex polygon's vertices in order around
    it) is Schur-stable: zero exclusion on a cover of [0, pi] and the argument principle (see
    the module docstring). With a schedule (``corners`` a tuple from :func:`_corners`, or
    ``fder`` and ``hf`` given): the polynomials at the fraction's midpoint, every member within
    sum_k fder_k rho^k times the half width ``hf`` of them."""
    if isinstance(corners, tuple):
        corners, fder, hf = corners
    n = corners.shape[1] - 1
    absc = np.abs(corners)
    kk = np.arange(n + 1, dtype=float)
    dabs = absc[:, 1:] * kk[1:]
    edges = np.linspace(0.0, math.pi, COVER_START + 1)
    lo, hi = edges[:-1], edges[1:]
    kept = []
    evaluated = 0
    while len(lo):
        evaluated += len(lo)
        if evaluated > COVER_BUDGET:
            return False, "the frequency cover needed more than its budget of intervals"
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
        delta = -2.0 * np.sin(0.5 * c) ** 2 + 1j * np.sin(c)
        vals = _horner(corners.astype(complex), delta)
        rho = 2.0 * np.sin(0.5 * np.minimum(hi, math.pi)) * (1.0 + 4 * U)
        S = _horner(absc, rho)
        L = _horner(dabs, rho) if n else np.zeros_like(S)
        err = (8.0 * (n + 2) * U + SLACK) * S + L * (8.0 * U * rho + 1e-300)
        fpart = _horner(fder, rho) * hf if fder is not None else np.zeros_like(S)
        r = np.max(L * h + err + fpart, axis=0) * (1.0 + 1e-9)
        dist = _hull_distance(vals)
        ok = dist > 2.0 * r
        stuck = (dist <= 2.0 * np.max(err + fpart, axis=0)) | (h < MIN_THETA)
        if np.any(~ok & stuck):
            theta = float(c[np.nonzero(~ok & stuck)[0][0]])
            return False, f"0 is not excluded from the value set at theta = {theta:.6g} rad"
        kept.append(np.stack([lo[ok], hi[ok]], axis=1))
        lo, hi = lo[~ok], hi[~ok]
        mid = 0.5 * (lo + hi)
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    cover = np.concatenate(kept)
    cover = cover[np.argsort(cover[:, 0])]
    if not (cover[0, 0] == 0.0 and cover[-1, 1] == math.pi and np.all(cover[1:, 0] == cover[:-1, 1])):
        return False, "the frequency cover has a gap"  # cannot happen: the bisection tiles [0, pi]
    ends = np.concatenate([cover[:, 0], cover[-1:, 1]])
    q = _horner(corners[:1].astype(complex), -2.0 * np.sin(0.5 * ends) ** 2 + 1j * np.sin(ends))[0]
    turns = 2.0 * float(np.sum(np.angle(q[1:] / q[:-1]))) / (2.0 * math.pi)
    inside = round(turns)
    if abs(turns - inside) > 1e-6 or inside != n:
        return False, f"the winding number says {turns:.6g} of {n} roots inside the unit circle"
    return True, f"{len(cover)} frequency intervals"


def _hull(points: list) -> list:
    """The convex hull of points (exact fractions) in order around it, collinear points dropped
    (Andrew's monotone chain; exact cross products)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _corners(P0, P1, P2, l_t: Interval, k_t: Interval, g: Interval, f: Interval | None = None):
    """The delta-form polynomials at the vertices of the convex hull of every (a, b) = (g l, g k)
    with g in ``g``, l in ``l_t`` and k in ``k_t``: the hull of the two rectangles g_lo R and
    g_hi R (a loop gain scales the rectangle from the origin), formed exactly. With a schedule's
    fraction interval ``f`` (coefficients FPoly): the polynomials at its midpoint, and per
    vertex the bound sum_j j |q_kj| on |dq_k/df| (0 <= f <= 1) for :func:`exclusion`."""
    pts = [(Fraction(gv) * Fraction(lv), Fraction(gv) * Fraction(kv))
           for gv in (g.lo, g.hi) for lv in (l_t.lo, l_t.hi) for kv in (k_t.lo, k_t.hi)]
    hull = _hull(pts)
    if f is None:
        return np.array([[float(c) for c in _padd(_padd(P0, [a * c for c in P1]), [b * c for c in P2])]
                         for a, b in hull])
    fc = (Fraction(f.lo) + Fraction(f.hi)) / 2
    at = [[FPoly.of(c).at(fc) for c in P] for P in (P0, P1, P2)]  # exactly, at the midpoint
    vals = [[float(c) for c in _padd(_padd(at[0], [a * c for c in at[1]]), [b * c for c in at[2]])] for a, b in hull]
    # |dq_k/df| <= sum_j j (|P0_kj| + |a| |P1_kj| + |b| |P2_kj|) for 0 <= f <= 1 (floats, inflated)
    der = [np.array([float(sum(j * abs(v) for j, v in enumerate(FPoly.of(c).c))) for c in P]) for P in (P0, P1, P2)]
    n = max(len(x) for x in der)
    der = [np.pad(x, (0, n - len(x))) for x in der]
    fder = [der[0] + abs(float(a)) * der[1] + abs(float(b)) * der[2] for a, b in hull]
    return np.array(vals), np.array(fder) * (1.0 + 1e-9), float(Fraction(f.hi) - fc) * (1.0 + 1e-12)


# ---- the search ----

@dataclass
class _Case:
    """One combination of the discrete values: a tissue law (or population member), a velocity
    damping, a delay, and the values of the discrete parameters."""

    model: str
    variant: str
    fixed: dict  # discrete tissue parameter values (a population member's: all)
    velocity_damping: float
    delay: int
    continuous: list  # Range of the continuous dimensions, in order
    label: str


def _cases(spec, ranges: list[Range], tissues: list) -> list[_Case]:
    by = {r.name: r for r in ranges}
    other_discrete = [r for r in ranges if r.values and not r.name.startswith("tissue.")
                      and r.name not in ("velocity_damping", "delay_samples")]
    cont_other = [r for r in ranges if not r.values and not r.name.startswith("tissue.")
                  and r.name not in ("velocity_damping", "delay_samples")]
    kv, dl = by["velocity_damping"], by["delay_samples"]
    kvs = kv.values or ((kv.lo, 0.5 * (kv.lo + kv.hi), kv.hi) if kv.hi > kv.lo else (kv.lo,))  # a range: searched only
    delays = tuple(int(v) for v in (dl.values or (dl.lo,)))
    out = []
    for t in tissues:
        if isinstance(t, Contact):
            model, variant, base = t.model, t.damping_exponent, [{k: float(v) for k, v in t.params.items()}]
            tissue_cont = []
        else:
            model, variant = t, spec.simulation.tissue.damping_exponent if t == spec.simulation.tissue.model else "beta"
            tr = [r for r in ranges if r.name.startswith("tissue.")]
            disc = [r for r in tr if r.values]
            tissue_cont = [r for r in tr if not r.values]
            base = [dict(zip([r.name[7:] for r in disc], combo)) for combo in
                    itertools.product(*[r.values for r in disc])] or [{}]
        for fixed, v, dly in itertools.product(base, kvs, delays):
            for combo in itertools.product(*[r.values for r in other_discrete]) if other_discrete else [()]:
                extra = [Range(r.name, x, x) for r, x in zip(other_discrete, combo)]
                label = ", ".join([model] + [f"{k} = {val:g}" for k, val in fixed.items() if len(base) > 1]
                                  + [f"Kv = {v:g}", f"delay {dly}"] + [f"{r.name} = {r.lo:g}" for r in extra])
                out.append(_Case(model, variant, fixed, float(v), dly, tissue_cont + cont_other + extra, label))
    return out


def _points(case: _Case, unit: np.ndarray) -> dict:
    """The physical values of normalized points ``unit`` (P, dims) of a case's box."""
    vals = {}
    for j, r in enumerate(case.continuous):
        vals[r.name] = r.lo + (r.hi - r.lo) * unit[:, j]
    return vals


def _samples(case: _Case, vals: dict, n: int) -> Samples:
    law = LAWS[case.model]
    tissue = {k: np.full(n, case.fixed[k]) if k in case.fixed else np.asarray(vals[f"tissue.{k}"], dtype=float)
              for k in law.parameters}
    one = np.ones(n)
    return Samples(index=np.arange(n), tissue_model=np.full(n, case.model), tissue=tissue,
                   damping_exponent=np.full(n, case.variant), gain=one * vals["robot_gain"],
                   velocity_damping=one * case.velocity_damping, delay_samples=np.full(n, case.delay, dtype=np.int64),
                   noise_std=one * 0.0, bias=one * 0.0, final=one * vals["force_n"])


def _intervals(case: _Case, lo: np.ndarray, hi: np.ndarray) -> dict:
    out = {}
    for j, r in enumerate(case.continuous):
        a = r.lo + (r.hi - r.lo) * lo[j]
        b = r.lo + (r.hi - r.lo) * hi[j]
        out[r.name] = Interval(math.nextafter(min(a, b), -math.inf), math.nextafter(max(a, b), math.inf)) \
            if r.hi > r.lo else Interval(r.lo)
    return out


def _enclose(case: _Case, iv: dict) -> tuple[Interval, Interval, Interval]:
    """(lambda_tilde, K_tilde, g) enclosing a box's loops."""
    law = LAWS[case.model]
    p = {k: Interval(case.fixed[k]) if k in case.fixed else iv[f"tissue.{k}"] for k in law.parameters}
    k_t, l_t = law.enclosure(p, iv["force_n"], case.variant)
    return Interval.of(l_t), Interval.of(k_t), iv["robot_gain"]


class _Polys:
    """The loop polynomials of one case, per grid cell of a schedule (cell None: unscheduled),
    and the cell and fraction interval of a box."""

    def __init__(self, d, case: _Case):
        self.d, self.case, self._cache = d, case, {}
        self.sched = _double_model(d).program.schedule if d.scheduled else None
        self.force = next(j for j, r in enumerate(case.continuous) if r.name == "force_n")

    def at(self, cell, delay: int):
        key = (cell, delay)
        if key not in self._cache:
            kv = self.case.velocity_damping
            self._cache[key] = (loop_polynomials(self.d, kv, delay) if cell is None else
                                scheduled_polynomials(self.d, cell, kv, delay))
        return self._cache[key]

    def initial(self, dims: int) -> list:
        """The full box, split at the schedule's grid forces (each part in one cell)."""
        box = [(np.zeros(dims), np.ones(dims))]
        if self.sched is None:
            return box
        r = self.case.continuous[self.force]
        cuts = sorted({0.0, 1.0} | {(g - r.lo) / (r.hi - r.lo) for g in self.sched.grid if r.lo < g < r.hi}) \
            if r.hi > r.lo else [0.0, 1.0]
        out = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            lo, hi = np.zeros(dims), np.ones(dims)
            lo[self.force], hi[self.force] = a, b
            out.append((lo, hi))
        return out

    def cell(self, iv: dict):
        """(grid cell, interval of the fraction f the controller computes) of a box's forces;
        (None, None) unscheduled. Outside the grid the end designs are held (f = 0)."""
        if self.sched is None:
            return None, None
        F = iv["force_n"]
        grid, inv = self.sched.grid, self.sched.inv
        mid = 0.5 * (F.lo + F.hi)
        if mid <= grid[0]:
            return 0, Interval(0.0)
        if mid >= grid[-1]:
            return len(grid) - 1, Interval(0.0)
        i = max(k for k in range(len(grid) - 1) if grid[k] <= mid)
        f = (F - grid[i]) * Interval(inv[i])
        return i, Interval(max(0.0, f.lo), min(1.0, f.hi))


def _extent(enc) -> float:
    """How far a box's loops spread in (a, b): the relative widths of g lambda_tilde and g K_tilde."""
    l_t, k_t, g = enc
    a, b = Interval.of(l_t) * g, Interval.of(k_t) * g
    return sum((x.hi - x.lo) / x.hi for x in (a, b) if x.hi > 0)


def _split_dimension(case: _Case, polys: "_Polys", lo, hi, splittable, cell, enc, f) -> int:
    """The side of an unproved box to halve: the force when the schedule's fraction is what
    failed (the box is proved with the fraction held at its midpoint), else the side whose
    collapse narrows the box's loops in (a, b) the most (ties: the widest)."""
    if f is not None and f.hi > f.lo and splittable[polys.force]:
        held = _corners(*polys.at(cell, case.delay), *enc, f)
        if exclusion(held[0], held[1], 0.0)[0]:
            return polys.force
    best, pick = math.inf, int(np.argmax((hi - lo) * splittable))
    for j in np.nonzero(splittable)[0]:
        lo2, hi2 = lo.copy(), hi.copy()
        lo2[j] = hi2[j] = 0.5 * (lo[j] + hi[j])
        e = _extent(_enclose(case, _intervals(case, lo2, hi2)))
        if e < best - 1e-12:
            best, pick = e, int(j)
    return pick


def _covered(d, case: _Case) -> str | None:
    """Why the proof does not cover a case (None: it does)."""
    law = LAWS[case.model]
    if law.lag:
        return f"{case.model} has a force lag (the plant's denominator depends on its time constant)"
    if law.enclosure is None:
        return f"{case.model} has no linearization enclosure"
    return None


def certify(d, resolution: int = DEFAULT_RESOLUTION, progress=None, box_budget: int = BOX_BUDGET,
            mapper=None) -> Certificate:
    """Decide whether every frozen true loop over ``d``'s uncertainty box is Schur-stable (see
    the module docstring). ``resolution``: boxes are split down to 1/resolution of the full box
    in every dimension before a part is left unproved; ``box_budget`` boxes at most per case (a
    combination of the discrete values). ``mapper(fn, jobs, say)``: runs ``fn(*job)`` for every
    job and returns the results in order (e.g. on Dask; default: here, one after the other,
    stopping at the first counterexample). The verdict and every number are the same either way:
    the cases are independent and merged in their order, the first counterexample in that order
    ending the merge.

    Examples
    --------
    >>> from hcsynth import certify, design, load_spec
    >>> cert = certify(design(load_spec("examples/robust-hc-p5.yaml")))
    >>> cert.verdict, cert.counterexample["delay_samples"], cert.counterexample["spectral_radius"] > 1
    ('refuted', 1, True)
    """
    t0 = time.perf_counter()
    spec = d.spec
    ranges, tissues = box_of(spec)
    by = {r.name: r for r in ranges}
    reasons = []
    if by["velocity_damping"].hi > by["velocity_damping"].lo and not by["velocity_damping"].values:
        reasons.append("a range of velocity damping (certified as its values only: give a choice)")
    cases = _cases(spec, ranges, tissues)
    if len(cases) > MAX_CASES:
        raise SpecError(spec.source, "uncertainty", f"{len(cases)} combinations of discrete values (choices, "
                        "members, delays, velocity dampings)", f"at most {MAX_CASES} to certify one by one")
    reason = reasons[0] if reasons else None
    say = progress or (lambda _msg: None)
    jobs = [(spec, case, reason, resolution, box_budget) for case in cases]
    if mapper is None:  # in this process, stopping at the first counterexample
        results = []
        for i, job in enumerate(jobs):
            say(f"[{i + 1}/{len(cases)}] {cases[i].label}")
            results.append(certify_case(*job[1:], d=d))
            if results[-1]["counter"] is not None:
                break
    else:
        results = mapper(_remote_case, jobs, say)
    method, unproved, worst_pts, proofs = [], [], [], []
    counter = None
    boxes = points = 0
    for case, r in zip(cases, results):
        method.append(r["method"])
        unproved.extend(r["unproved"])
        worst_pts.extend(r["worst"])
        boxes += r["boxes"]
        points += r["points"]
        if r["counter"] is not None:
            counter = r["counter"]
            break
        if r["rects"] is not None:
            proofs.append((case, _Polys(d, case), r["rects"]))
    fraction = sum(u["volume_fraction"] for u in unproved) / max(1, len(cases))
    verdict = "refuted" if counter is not None else "inconclusive" if unproved else "proved"
    if progress and verdict == "proved":
        progress("bounds on the worst margins over the box")
    worst = _worst(worst_pts)
    if verdict == "proved":
        worst.update(_proved_bounds(d, proofs, worst))
    box = {r.name: r.as_json() for r in ranges}
    if spec.uncertainty.population:
        box["tissue"] = {"members": [c.as_dict() for c in spec.uncertainty.population]}
    return Certificate(verdict=verdict, box=box, certify_sigma=spec.uncertainty.certify_sigma,
                       counterexample=counter, worst=worst, method=method, unproved=unproved,
                       unproved_fraction=float(fraction), boxes=boxes, points=points,
                       elapsed_s=time.perf_counter() - t0, resolution=resolution, reasons=reasons)


_DESIGNS: dict = {}


def _remote_case(spec, case, reason, resolution: int, box_budget: int) -> dict:
    """:func:`certify_case` on a worker: the design made there (once per spec and process)."""
    from ..control.design import design

    key = spec.sha256()
    if key not in _DESIGNS:
        _DESIGNS.clear()
        _DESIGNS[key] = design(spec)
    return certify_case(case, reason, resolution, box_budget, d=_DESIGNS[key])


def certify_case(case: "_Case", reason, resolution: int, box_budget: int, d) -> dict:
    """One case of ``d``'s box (see :func:`certify`): its method entry, unproved boxes, the
    evaluated points' margins, a counterexample or None, the proved boxes (None unless the whole
    case is proved), and the boxes and points it took."""
    out = {"method": None, "unproved": [], "worst": [], "counter": None, "rects": None, "boxes": 0, "points": 0}
    keep = ("linear_stable",) + WORST_KEYS

    def note(res):
        out["worst"].append({k: res[k] for k in keep})

    dims = len(case.continuous)
    active = np.array([r.hi > r.lo for r in case.continuous], dtype=bool)  # the others are points
    # corners and centre first: a counterexample there ends the search
    corners = np.full((2 ** int(active.sum()) + 1, dims), 0.5)
    if active.any():
        corners[:-1, active] = np.array(list(itertools.product((0.0, 1.0), repeat=int(active.sum()))))
    res = linear_analysis(d, _samples(case, _points(case, corners), len(corners)))
    out["points"] += len(corners)
    note(res)
    bad = np.nonzero(res["spectral_radius"] > 1.0 + REFUTE_MARGIN)[0]
    if len(bad):
        j = bad[np.argmax(res["spectral_radius"][bad])]
        out["counter"] = _counterexample(case, _points(case, corners[j:j + 1]), float(res["spectral_radius"][j]))
        out["method"] = {"case": case.label, "theorem": "eigenvalues of the closed loop at a corner of the box",
                         "verdict": "refuted"}
        return out
    why = _covered(d, case) or reason
    if why is not None:
        out["unproved"].append({"case": case.label, "box": {r.name: [r.lo, r.hi] for r in case.continuous},
                                "volume_fraction": 1.0, "why": why})
        out["method"] = {"case": case.label, "theorem": f"not covered: {why}; corners and centre searched",
                         "verdict": "inconclusive"}
        return out
    polys = _Polys(d, case)
    stack = polys.initial(dims)
    proved = 0
    left = []
    rects = []
    while stack:
        lo, hi = stack.pop()
        out["boxes"] += 1
        if out["boxes"] > box_budget:
            left.append((lo, hi))
            left.extend(stack)
            break
        iv = _intervals(case, lo, hi)
        enc = _enclose(case, iv)
        cell, f = polys.cell(iv)
        ok, _ = exclusion(_corners(*polys.at(cell, case.delay), *enc, f))
        if ok:
            proved += 1
            rects.append((cell, enc, f))
            continue
        centre = (0.5 * (lo + hi))[None]
        r = linear_analysis(d, _samples(case, _points(case, centre), 1), margins=False)
        out["points"] += 1
        note(r)
        if r["spectral_radius"][0] > 1.0 + REFUTE_MARGIN:
            out["counter"] = _counterexample(case, _points(case, centre), float(r["spectral_radius"][0]))
            out["method"] = {"case": case.label, "theorem": "eigenvalues of the closed loop at a point of the box",
                             "verdict": "refuted"}
            return out
        width = (hi - lo) * active
        if not active.any() or np.max(width) <= 1.0 / resolution:
            left.append((lo, hi))
            continue
        j = _split_dimension(case, polys, lo, hi, width > 1.0 / resolution, cell, enc, f)
        mid = 0.5 * (lo[j] + hi[j])
        hi1, lo2 = hi.copy(), lo.copy()
        hi1[j], lo2[j] = mid, mid
        stack.extend([(lo, hi1), (lo2, hi)])
    for lo, hi in left:
        out["unproved"].append({"case": case.label, "box": {r.name: [r.lo + (r.hi - r.lo) * x, r.lo + (r.hi - r.lo) * y]
                                                            for r, x, y in zip(case.continuous, lo, hi)},
                                "volume_fraction": float(np.prod((hi - lo)[active])),
                                "why": "not proved at this resolution"})
    out["method"] = {"case": case.label, "theorem": "zero exclusion and the argument principle on the affine "
                     "family over interval enclosures of (g lambda_tilde, g K_tilde)",
                     "verdict": "proved" if not left else "inconclusive", "boxes_proved": proved}
    out["rects"] = None if left else rects
    return out


def _counterexample(case: _Case, vals: dict, radius: float) -> dict:
    law = LAWS[case.model]
    tissue = {"model": case.model, **{k: float(case.fixed[k]) if k in case.fixed else float(vals[f"tissue.{k}"][0])
                                      for k in law.parameters}}
    if law.variants and case.variant != law.variants[0]:
        tissue["damping_exponent"] = case.variant
    return {"tissue": tissue, "force_n": float(vals["force_n"][0]), "robot_gain": float(vals["robot_gain"][0]),
            "velocity_damping": case.velocity_damping, "delay_samples": case.delay, "spectral_radius": radius}


WORST_KEYS = ("gain_margin_db", "gain_margin_low_db", "delay_margin_samples", "disk_alpha")
BOUND_STEPS = 12  # bisection steps of a proved lower bound on the worst gain margins
MAX_EXTRA_DELAY = 8  # whole extra samples of delay a lower bound on the integer delay margin tries


def _worst(parts: list) -> dict:
    """Over the evaluated points: each margin's smallest value, an upper bound on its worst over
    the box (a point of the box has it); the lower bounds, where proved, come from
    :func:`_proved_bounds`."""
    out = {}
    for k in WORST_KEYS:
        vals = np.concatenate([p[k][p["linear_stable"]] for p in parts]) if parts else np.array([])
        vals = vals[np.isfinite(vals)]
        out[k] = {"upper": float(vals.min()) if len(vals) else None, "lower": None}
    out["delay_margin_int_samples"] = {"upper": None, "lower": None}
    return out


def _all_proved(proofs, gains: Interval) -> bool:
    """Whether every proved box is still proved with its loop gains multiplied by ``gains``."""
    for case, polys, rects in proofs:
        for cell, (l_t, k_t, g), f in rects:
            if not exclusion(_corners(*polys.at(cell, case.delay), l_t, k_t, g * gains, f))[0]:
                return False
    return True


def _proved_bounds(d, proofs, worst) -> dict:
    """Lower bounds on the worst margins over a proved box. A loop gain k on every loop of the
    box scales (a, b) by k: every box proved again with their gain ranges multiplied by [1, k] (by [1/k, 1] for gains below 1):
    the largest k for which every box is still proved bounds the worst gain margin from below
    (bisection in dB from 0 to the points' upper bound). Extra whole
    samples of delay: the proved boxes with the case's delay plus e, e = 1, 2, ..."""
    out = {}
    for key, up in (("gain_margin_db", True), ("gain_margin_low_db", False)):
        top = worst[key]["upper"]
        if top is None or not top > 0:
            continue
        lo, hi = 0.0, top
        for _ in range(BOUND_STEPS):
            mid = 0.5 * (lo + hi)
            k = 10.0 ** (mid / 20.0)
            ok = _all_proved(proofs, Interval(1.0, math.nextafter(k, math.inf)) if up
                             else Interval(math.nextafter(1.0 / k, 0.0), 1.0))
            lo, hi = (mid, hi) if ok else (lo, mid)
        out[key] = {"upper": top, "lower": lo}
    extra = 0
    for e in range(1, MAX_EXTRA_DELAY + 1):
        ok = True
        for case, polys, rects in proofs:
            if not all(exclusion(_corners(*polys.at(cell, case.delay + e), *enc, f))[0] for cell, enc, f in rects):
                ok = False
                break
        if not ok:
            break
        extra = e
    out["delay_margin_int_samples"] = {"upper": None, "lower": extra}
    return out


def counterexample_spec(spec, counterexample: dict) -> dict:
    """A plain spec whose simulation is the counterexample's loop (``hcsynth simulate`` shows
    it grow)."""
    c = counterexample
    return loop_spec(spec, c["tissue"], c["force_n"], c["robot_gain"], c["velocity_damping"], c["delay_samples"],
                     growing=c["spectral_radius"])


def as_json(cert: Certificate) -> dict:
    """``hcsynth certify --json`` (docs/api.md), numbers in the units their keys name."""
    return {"verdict": cert.verdict, "box": cert.box, "certify_sigma": cert.certify_sigma,
            "counterexample": cert.counterexample, "worst": cert.worst, "method": cert.method,
            "unproved": cert.unproved, "unproved_volume_fraction": cert.unproved_fraction,
            "not_covered": cert.reasons, "boxes": cert.boxes, "points_evaluated": cert.points,
            "resolution": cert.resolution, "elapsed_s": cert.elapsed_s}
