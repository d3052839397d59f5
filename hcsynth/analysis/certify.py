"""Certified robust stability over the uncertainty box (docs/method.md, "Certification").

The box is the spec's ``uncertainty:`` block read as ranges: a uniform's [low, high], a
normal or lognormal truncated at ``uncertainty.certify_sigma`` standard deviations, a
choice's values and a population's members one by one, the robot's velocity damping and
delay as their values, and the set-points ``uncertainty.reference.final``. Every point of it
is a frozen true loop: the tissue linearized at the set-point, on the true axis with the true
robot gain and delay, closed by the designed controller (the loop every margin of the tool
analyses). ``certify`` decides whether every such loop is Schur-stable.

The method, for a contact law with an ``enclosure`` (every built-in law but Maxwell): the
sampled plant is ``g (lambda_tilde N_l(z) + K_tilde N_K(z)) / Den(z)`` with N_l, N_K and Den
fixed by the axis (velocity damping), a lag law's rate and the sample time, so for a fixed
plant structure and delay the closed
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
the double matrices of the controller and the axis's ZOH; the vertices' combinations are
formed in floats, their rounding bounded relative to their terms' magnitudes, and a relative
slack of SLACK covers the ZOH's own rounding. A box that cannot be proved is split (the side
:func:`_split_dimension` picks) down to 1/resolution of the full box; a point is
refuted when the eigenvalues of its closed loop put a pole beyond 1 + REFUTE_MARGIN.

A scheduled controller frozen at a force inside grid cell i has coefficients t + f d, affine
in the fraction f the controller computes: its program evaluated in exact arithmetic over
polynomials in f gives Q's coefficients as polynomials in f, and a box (split at the grid's
forces) adds to every value's distance the bound sum_j j |q_kj| rho^k on |dQ/df| times the
half width of its fraction interval.

The plant's structure (a lag law's rate 1/gamma, a range of velocity damping) enters the
polynomials through the ZOH: on a box, Q is formed at the structure's centre and every value's
distance grows by the half widths times bounds on |dQ/d(structure)| over the whole box, from
a ball-arithmetic exponential of [[M, M'], [0, M]] (the ZOH and its derivative) and forward
differentiation of the polynomials in interval arithmetic (:func:`plant_derivative_bounds`).
A law without an enclosure is searched at its box's corners and centre only and left
inconclusive.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..control.margins import DiskMargin, compensator_delta
from ..distributions import FAMILIES
from ..errors import SpecError
from ..numerics import Ball, Interval, ball_expm_minus_identity, exact_array, exact_charpoly, zoh
from ..physics.laws import LAWS, Contact
from .schedule import _double_model, program_compensator, split_compensator
from . import design_of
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
    elapsed_s: float  # in all
    resolution: int
    reasons: list = field(default_factory=list)
    bounds_s: float = 0.0  # of elapsed_s, the proved bounds on the worst margins (after the verdict)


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

    def taylor(self, f0: Fraction) -> list:
        """The coefficients T_m of p(f0 + e) = sum_m T_m e^m, exactly (Horner's shift)."""
        c = list(self.c)
        for i in range(len(c)):
            for k in range(len(c) - 2, i - 1, -1):
                c[k] += f0 * c[k + 1]
        return c


def _matmul(A, B):
    return np.array([[sum((A[i][k] * B[k][j] for k in range(len(B))), Fraction(0)) for j in range(len(B[0]))]
                     for i in range(len(A))], dtype=object)


def _axis(velocity_damping: float, rate: float | None = None, channel: str = "K") -> tuple[np.ndarray, np.ndarray]:
    """A and B of the true plant from U to the force in a realization whose ZOH certify forms
    its polynomials from: the axis [x, xd] (the force's coefficient row picks the channel), and
    for a lag law a third state w with w' = rate (c x + l xd - w), the channel's (c, l) =
    (1, 0) for K_tilde and (0, 1) for lambda_tilde, the force w. Both are affine in
    (velocity_damping, rate)."""
    if rate is None:
        return np.array([[0.0, 1.0], [0.0, -float(velocity_damping)]]), np.array([[0.0], [1.0]])
    c, lam = (1.0, 0.0) if channel == "K" else (0.0, 1.0)
    return (np.array([[0.0, 1.0, 0.0], [0.0, -float(velocity_damping), 0.0], [rate * c, rate * lam, -rate]]),
            np.array([[0.0], [1.0], [0.0]]))


def _output(n: int, channel: str) -> np.ndarray:
    """The force row of :func:`_axis`'s realization: w (lag), else x or xd by channel."""
    c = np.zeros(n)
    c[n - 1 if n == 3 else (0 if channel == "K" else 1)] = 1.0
    return c


def plant_polynomials(velocity_damping: float, ts: float, rate: float | None = None) -> tuple[list, list, list]:
    """(Den, N_lambda, N_K) of the sampled plant in delta form, exact fractions of the double
    ZOH: the plant is (lambda_tilde N_lambda + K_tilde N_K) / Den, times the robot gain. With a
    lag ``rate`` (1 / the lag's time constant): the two channels' ZOH assembled on one axis
    block and one decay, so that they share Den exactly."""
    A, B = _axis(velocity_damping, rate, "K")
    _, G, D = zoh(A, B, ts)
    mats = {"K": (D, G)}
    if rate is None:
        mats["lambda"] = (D, G)
    else:
        _, G2, D2 = zoh(*_axis(velocity_damping, rate, "lambda"), ts)
        D_l, G_l = D.copy(), G.copy()
        D_l[2, :2], G_l[2] = D2[2, :2], G2[2]
        mats["lambda"] = (D_l, G_l)
    Den = _charpoly_low(exact_array(D))
    N = {}
    for name, (Dm, Gm) in mats.items():
        cc = exact_array(_output(Dm.shape[0], name)[None, :])
        N[name] = _padd(_charpoly_low(exact_array(Dm) - exact_array(Gm) @ cc), [-v for v in Den])
    return Den, N["lambda"], N["K"]


class _Dual:
    """An interval value and an interval derivative in one direction: forward differentiation
    whose every result encloses the exact derivative at every point of the operands' box (the
    + and * :func:`hcsynth.numerics.exact_charpoly` needs)."""

    __slots__ = ("v", "d")

    def __init__(self, v: Interval, d: Interval):
        self.v, self.d = v, d

    @staticmethod
    def of(x) -> "_Dual":
        if isinstance(x, _Dual):
            return x
        f = float(x)
        return _Dual(Interval(f) if Fraction(f) == x else Interval._out(f, f), Interval(0.0))

    def __add__(self, o):
        o = _Dual.of(o)
        return _Dual(self.v + o.v, self.d + o.d)

    __radd__ = __add__

    def __neg__(self):
        return _Dual(-self.v, -self.d)

    def __sub__(self, o):
        return self + (-_Dual.of(o))

    def __rsub__(self, o):
        return _Dual.of(o) + (-self)

    def __mul__(self, o):
        o = _Dual.of(o)
        return _Dual(self.v * o.v, self.v * o.d + self.d * o.v)

    __rmul__ = __mul__


def _magnitude(iv: Interval) -> float:
    return max(abs(iv.lo), abs(iv.hi))


def _pdet(M: list) -> list:
    """The determinant of a small square matrix of polynomials (lowest power first; entries of
    any ring :func:`_pmul` takes), by Laplace expansion along the first row."""
    if not M:
        return [1]
    if len(M) == 1:
        return M[0][0]
    out = [0]
    for k in range(len(M)):
        sub = _pdet([row[:k] + row[k + 1:] for row in M[1:]])
        term = _pmul(M[0][k], sub)
        out = _padd(out, term if k % 2 == 0 else [-v for v in term])
    return out


def plant_derivative_bounds(velocity_damping: Interval, rate: Interval | None, ts: float) -> dict:
    """Per direction with a width (``velocity_damping``, ``rate``): bounds on |d/d(direction)|
    of the coefficients of (Den, N_lambda, N_K) of :func:`plant_polynomials` over the whole box
    of (velocity damping, rate), lowest power first. The ZOH and its derivative come from one
    rigorous ball exponential of [[M, M'], [0, M]] (M = [[A, B], [0, 0]] Ts over the box, M' its
    derivative: the top-right block of the exponential is the derivative of the top-left), and
    the polynomials' derivatives from forward differentiation of the characteristic polynomial
    in interval arithmetic."""
    dirs = [name for name, iv in (("velocity_damping", velocity_damping), ("rate", rate))
            if iv is not None and iv.hi > iv.lo]
    out = {}
    for direction in dirs:
        polys = {}
        for channel in ("K", "lambda"):
            A_lo, B = _axis(velocity_damping.lo, None if rate is None else rate.lo, channel)
            A_hi, _ = _axis(velocity_damping.hi, None if rate is None else rate.hi, channel)
            n = A_lo.shape[0]
            m = n + 1
            if rate is not None or channel == "K":  # an algebraic law's channels share one axis
                lo, hi = np.zeros((m, m)), np.zeros((m, m))
                lo[:n, :n], hi[:n, :n] = np.minimum(A_lo, A_hi), np.maximum(A_lo, A_hi)  # affine: the ends bound
                lo[:n, n:], hi[:n, n:] = B, B
                dM = np.zeros((m, m))
                if direction == "velocity_damping":
                    dM[1, 1] = -1.0
                else:
                    c, lam = (1.0, 0.0) if channel == "K" else (0.0, 1.0)
                    dM[2, :3] = (c, lam, -1.0)
                Z = np.zeros((2 * m, 2 * m)), np.zeros((2 * m, 2 * m))
                for big, small in zip(Z, (lo, hi)):
                    big[:m, :m] = big[m:, m:] = small
                    big[:m, m:] = dM
                elo, ehi = ball_expm_minus_identity(Ball.of_interval(*Z).scale(ts)).lo_hi()

            def dual(i, j):
                return _Dual(Interval(elo[i, j], ehi[i, j]), Interval(elo[i, m + j], ehi[i, m + j]))

            D = [[dual(i, j) for j in range(n)] for i in range(n)]
            G = [dual(i, n) for i in range(n)]
            o = int(np.argmax(_output(n, channel)))
            den = exact_charpoly(np.array(D, dtype=object))[::-1]
            # N = c adj(delta I - D) G = sum_j (-1)^(o+j) minor_jo G_j: no difference of two
            # characteristic polynomials, whose leading terms would cancel only in exact arithmetic
            P = [[[-D[i][j], 1] if i == j else [-D[i][j]] for j in range(n)] for i in range(n)]
            num = [0]
            for j in range(n):
                minor = [[P[r][k] for k in range(n) if k != o] for r in range(n) if r != j]
                term = [G[j] * v for v in _pdet(minor)]
                num = _padd(num, term if (o + j) % 2 == 0 else [-v for v in term])
            polys["Den"] = [_magnitude(_Dual.of(v).d) for v in den] if "Den" not in polys else \
                [min(a, _magnitude(_Dual.of(v).d)) for a, v in zip(polys["Den"], den)]
            polys[channel] = [_magnitude(_Dual.of(v).d) for v in num]
        out[direction] = (np.array(polys["Den"]), np.array(polys["lambda"]), np.array(polys["K"]))
    return out


def _compensator_polynomials(Md, K, La) -> tuple[list, list]:
    """(Dd, Dn) of a compensator in delta form (Md = M - I, K, La: exact entries, fractions or
    FPoly): D(z) = Dn / Dd."""
    m = Md.shape[0]
    I_m = np.array([[Fraction(int(i == j)) for j in range(m)] for i in range(m)], dtype=object)
    Dd = _charpoly_low(Md)
    lak = _matmul(La, K)[0, 0]
    Dn = _padd(_padd(_charpoly_low(Md - _matmul(K, _matmul(La, Md + I_m))), [-c for c in Dd]), [lak * c for c in Dd])
    return Dd, Dn


def _delay_poly(delay: int) -> list:
    zd = [Fraction(1)]
    for _ in range(int(delay)):
        zd = _pmul(zd, [Fraction(1), Fraction(1)])
    return zd


def _polynomials(Md, K, La, velocity_damping: float, delay: int, ts: float,
                 rate: float | None = None) -> tuple[list, list, list]:
    """(P0, P_lambda, P_K) of a compensator in delta form (Md = M - I, K, La: exact entries,
    fractions or FPoly) on an axis of ``velocity_damping`` with ``delay`` samples (and a lag
    law's ``rate``)."""
    Dd, Dn = _compensator_polynomials(Md, K, La)
    Den, Nl, NK = plant_polynomials(velocity_damping, ts, rate)
    return _pmul(_pmul(Den, Dd), _delay_poly(delay)), _pmul(Nl, Dn), _pmul(NK, Dn)


def _loop_compensator(d) -> tuple:
    """(M - I, K, La) of an unscheduled controller, exact fractions of its double matrices."""
    ref = d.loop()
    Md = exact_array(ref.M_minus_I if ref.M_minus_I is not None else
                     compensator_delta(d.Phi_a_minus_I, d.Gamma_a, d.C_a, d.L_aug, d.kalman_gain))
    return Md, exact_array(ref.K), exact_array(ref.La)


def _scheduled_compensator(d, cell: int) -> tuple:
    """(M - I, K, La) of a scheduled controller frozen inside grid cell ``cell`` (its coefficients
    tables[k][cell] + f deltas[k][cell]): entries polynomials in f (FPoly), the program evaluated
    in exact arithmetic on the lowered controller's double tables (the last cell: the end design,
    f = 0)."""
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
    return M - I_m, K, La


def loop_polynomials(d, velocity_damping: float, delay: int, rate: float | None = None) -> tuple[list, list, list]:
    """(P0, P_lambda, P_K): Q = P0 + g lambda_tilde P_lambda + g K_tilde P_K, the delta-form
    characteristic polynomial of the frozen loop of an unscheduled controller with ``delay``
    samples on an axis of ``velocity_damping`` (and a lag law's ``rate``, 1 / its time
    constant), lowest power first, exact fractions of the double matrices."""
    return _polynomials(*_loop_compensator(d), velocity_damping, delay, d.sample_time, rate)


def scheduled_polynomials(d, cell: int, velocity_damping: float, delay: int,
                          rate: float | None = None) -> tuple[list, list, list]:
    """The same for a scheduled controller frozen inside grid cell ``cell``: coefficients
    polynomials in the fraction f (FPoly) of :func:`_scheduled_compensator`."""
    return _polynomials(*_scheduled_compensator(d, cell), velocity_damping, delay, d.sample_time, rate)


# ---- zero exclusion over a polygon of (a, b) ----

def _evaluation_slack(n: int) -> float:
    """The relative bound, on sum_k |c_k| rho^k, of the rounding of a degree-n polynomial
    evaluated in floats, plus SLACK for the coefficients' own rounding (the ZOH's)."""
    return 8.0 * (n + 2) * U + SLACK


def _powers(x: np.ndarray, n: int) -> np.ndarray:
    """x^0 .. x^n (n + 1, len(x)), by repeated multiplication."""
    out = np.empty((n + 1, len(x)), dtype=x.dtype)
    out[0] = 1.0
    for k in range(1, n + 1):
        out[k] = out[k - 1] * x
    return out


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


def exclusion(fam: "_Split", budget: int = COVER_BUDGET, multiplier=None, start: np.ndarray | None = None,
              keep: list | None = None) -> tuple[bool, str]:
    """Whether every polynomial of the family ``fam`` (from :func:`_corners`: delta-form
    polynomials, lowest power first, the images of a convex polygon's vertices in order around
    it, each member within its allowance of them) is Schur-stable: zero exclusion on a cover of
    [0, pi] and the argument principle (see the module docstring). With a ``multiplier`` (a
    :class:`DiskMultiplier` or :class:`DelayMultiplier`; ``fam`` split by ``_corners(...,
    split=True)``): the family P0 + m N for every m of the multiplier's set (m = 1 among them),
    the loop's numerator times every gain of a disk or every rotation of a delay. ``start``: the
    cover's first intervals (the edges of a tiling of [0, pi], e.g. a similar family's cover:
    fewer halvings), else COVER_START equal ones; ``keep``: a list the proved cover's edges are
    appended to."""
    n = len(fam.p0) - 1
    kk = np.arange(n + 1, dtype=float)
    abs0, absn = np.abs(fam.p0), np.abs(fam.n)
    d0, dn = abs0[1:] * kk[1:], absn[:, 1:] * kk[1:]
    d20, d2n = abs0[2:] * kk[2:] * (kk[2:] - 1.0), absn[:, 2:] * kk[2:] * (kk[2:] - 1.0)
    fraction = fam.g0 is not None  # a schedule's first-order fraction term, evaluated on the cover
    if fraction:
        ag0, agn = _fit(fam.ag0, n + 1), np.stack([_fit(x, n + 1) for x in fam.agn])
        g0, gn = _fit(fam.g0, n + 1), np.stack([_fit(x, n + 1) for x in fam.gn])
        dg0, dgn = ag0[1:] * kk[1:], agn[:, 1:] * kk[1:]
    rel = _evaluation_slack(n)
    edges = np.linspace(0.0, math.pi, COVER_START + 1) if start is None else start
    lo, hi = edges[:-1], edges[1:]
    kept = []
    evaluated = 0
    while len(lo):
        evaluated += len(lo)
        if evaluated > budget:
            return False, "the frequency cover needed more than its budget of intervals"
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
        delta = -2.0 * np.sin(0.5 * c) ** 2 + 1j * np.sin(c)
        pw = _powers(delta, n)  # the power basis: rounding as Horner's, bounded by rel S
        p, nv = fam.p0.astype(complex) @ pw, fam.n.astype(complex) @ pw
        rho = 2.0 * np.sin(0.5 * np.minimum(hi, math.pi)) * (1.0 + 4 * U)
        R, Rc = _powers(rho, n), _powers(2.0 * np.sin(0.5 * c), n)

        def allowance(absx, dx, extra, R, with_h, slope=None, d2x=None):
            """Per interval (and vertex): rounding, the given allowance and (with_h) how far the
            polynomial moves over the interval, at the powers R: the derivative bound times the
            half width, or (given ``slope``, |dQ/dtheta| at the centre, and ``d2x``) the slope
            times it plus half the second-derivative bound times its square, the smaller."""
            L = dx @ R[:-1] if n else np.zeros(R.shape[1:])
            out = rel * (absx @ R) + L * (8.0 * U * R[1] + 1e-300) + extra @ R
            if not with_h:
                return out
            if slope is None:
                return out + L * h
            # |d^2 Q/dtheta^2| <= |Q''(delta)| + |Q'(delta)| (delta = e^{j theta} - 1)
            M2 = (d2x @ R[:-2] if n > 1 else 0.0) + L
            taylor = h * (slope + rel * (dx @ Rc[:-1] if n else 0.0)) + 0.5 * h * h * M2
            return out + np.minimum(L * h, taylor)

        # the slopes at the centres: |Q'(delta_c)| (|d delta/d theta| = 1)
        s0 = np.abs((fam.p0[1:] * kk[1:]).astype(complex) @ pw[:-1])
        sn = np.abs((fam.n[:, 1:] * kk[1:]).astype(complex) @ pw[:-1])
        r0 = allowance(abs0, d0, fam.extra0, R, True, s0, d20)
        rn = allowance(absn, dn, fam.extran, R, True, sn, d2n)
        f0, fn = allowance(abs0, d0, fam.extra0, Rc, False), allowance(absn, dn, fam.extran, Rc, False)
        if fraction:  # |G(delta)| <= |G(delta_c)| + its rounding + its derivative times the half width
            v0, vn = np.abs(g0.astype(complex) @ pw), np.abs(gn.astype(complex) @ pw)
            z0, zn = np.zeros(n + 1), np.zeros((len(gn), n + 1))
            r0, rn = r0 + v0 + allowance(ag0, dg0, z0, R, True), rn + vn + allowance(agn, dgn, zn, R, True)
            f0, fn = f0 + v0, fn + vn
        rn, fn = np.max(rn, axis=0), np.max(fn, axis=0)
        m_max = 1.0 if multiplier is None else multiplier.largest
        r = (r0 + m_max * rn) * (1.0 + 1e-9)
        dist = _hull_distance(p[None, :] + nv) if multiplier is None else multiplier.distance(p, nv, hi, 2.0 * r)
        ok = dist > 2.0 * r
        # given up where even the allowance at the centre itself (what halving tends to) is too big;
        # a multiplier's set grows with theta (a delay's arc), so there the distance at the centre too
        floor = 2.0 * (f0 + m_max * fn)
        at_c = dist.copy()
        if multiplier is not None and np.any(~ok):
            bad = np.nonzero(~ok)[0]
            at_c[bad] = multiplier.distance(p[bad], nv[:, bad], c[bad], floor[bad])
        stuck = (at_c <= floor) | (h < MIN_THETA)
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
    pw = _powers(-2.0 * np.sin(0.5 * ends) ** 2 + 1j * np.sin(ends), n)
    q = (fam.p0 + fam.n[0]).astype(complex) @ pw  # one member (m = 1, the first vertex)
    turns = 2.0 * float(np.sum(np.angle(q[1:] / q[:-1]))) / (2.0 * math.pi)
    inside = round(turns)
    if abs(turns - inside) > 1e-6 or inside != n:
        return False, f"the winding number says {turns:.6g} of {n} roots inside the unit circle"
    if keep is not None:
        keep.append(ends)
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


def _corners(P0, P1, P2, l_t: Interval, k_t: Interval, g: Interval, f: Interval | None = None,
             bounds: tuple | None = None, drop: str = "", split: bool = False):
    """The delta-form polynomials at the vertices of the convex hull of every (a, b) = (g l, g k)
    with g in ``g``, l in ``l_t`` and k in ``k_t``: the hull of the two rectangles g_lo R and
    g_hi R (a loop gain scales the rectangle from the origin), formed exactly. With a schedule's
    fraction interval ``f`` (coefficients FPoly): the polynomials at its midpoint fc, and the
    Taylor series of each coefficient there: the first-order term hf T_1(delta) kept as a
    polynomial that :func:`exclusion` evaluates on its cover, the higher ones bounded by
    sum_{m >= 2} |T_km| hf^m (hf: f's half width). With ``bounds`` (S0, S_lambda, S_K) of a
    box's plant structure (:meth:`_Polys.at`): per vertex S0 + |a| S_lambda + |b| S_K more.
    Either part is left out when ``drop`` names it ("fraction", "structure"). The vertices'
    polynomials are formed in floats, their rounding bounded in the allowance. Returns a
    :class:`_Split` for :func:`exclusion`: the vertices' polynomials (P0 zero), or with
    ``split`` P0 and the vertices' loop numerators N = a P1 + b P2 apart, each with its own
    allowance (for a multiplier family)."""
    pts = [(Fraction(gv) * Fraction(lv), Fraction(gv) * Fraction(kv))
           for gv in (g.lo, g.hi) for lv in (l_t.lo, l_t.hi) for kv in (k_t.lo, k_t.hi)]
    hull = _hull(pts)
    if f is None:
        at = [P0, P1, P2]
    else:
        fc = (Fraction(f.lo) + Fraction(f.hi)) / 2
        hf = Fraction(f.hi) - fc
        # each coefficient exactly at the midpoint, and the rest of its Taylor series there:
        # |q_k(f) - q_k(fc)| <= sum_{m >= 1} |T_km| hf^m for |f - fc| <= hf
        shifted = [[FPoly.of(c).taylor(fc) for c in P] for P in (P0, P1, P2)]
        at = [[t[0] for t in P] for P in shifted]
    n = max(len(P) for P in at)
    Pf = [_fit(np.array([float(c) for c in P]), n) for P in at]
    a = np.array([float(v[0]) for v in hull])[:, None]
    b = np.array([float(v[1]) for v in hull])[:, None]
    nv = a * Pf[1][None, :] + b * Pf[2][None, :]
    # the polynomials in floats: five roundings (P, a, b to double, two products, two sums)
    # relative to the terms' magnitudes
    extra0 = 8.0 * U * np.abs(Pf[0])
    extran = 8.0 * U * (np.abs(a) * np.abs(Pf[1])[None, :] + np.abs(b) * np.abs(Pf[2])[None, :])
    taylor = {}  # the fraction's first-order term, for exclusion to evaluate (none without a schedule)
    if f is not None and drop != "fraction":
        # the first-order term hf T_1(delta), evaluated where the cover is (it keeps the
        # cancellation between powers of delta that a bound on coefficients loses); the higher
        # ones bounded on their coefficients
        first = [_fit(np.array([float(t[1]) if len(t) > 1 else 0.0 for t in P]), n) * float(hf) for P in shifted]
        rest = [_fit(np.array([float(sum(abs(v) * hf ** m for m, v in enumerate(t) if m >= 2)) * (1.0 + 1e-12)
                               for t in P]), n) for P in shifted]
        extra0 = extra0 + rest[0] + 8.0 * U * np.abs(first[0])
        extran = extran + np.abs(a) * rest[1][None, :] + np.abs(b) * rest[2][None, :]
        gn = a * first[1][None, :] + b * first[2][None, :]
        agn = np.abs(a) * np.abs(first[1])[None, :] + np.abs(b) * np.abs(first[2])[None, :]
        extran = extran + 8.0 * U * agn
        taylor = {"g0": first[0], "ag0": np.abs(first[0]), "gn": gn, "agn": agn}
    if bounds is not None and drop != "structure":
        S = [_fit(x, n) for x in bounds]
        extra0 = extra0 + S[0]
        extran = extran + np.abs(a) * S[1][None, :] + np.abs(b) * S[2][None, :]
    if split:
        return _Split(Pf[0], extra0 * (1.0 + 1e-9), nv, extran * (1.0 + 1e-9), **taylor)
    zero = np.zeros(n)
    if taylor:  # P0's term joins each vertex's
        taylor = {"g0": zero, "ag0": zero, "gn": taylor["g0"][None, :] + taylor["gn"],
                  "agn": taylor["ag0"][None, :] + taylor["agn"]}
    return _Split(zero, zero, Pf[0][None, :] + nv, (extra0[None, :] + extran) * (1.0 + 1e-9), **taylor)


@dataclass(frozen=True)
class _Split:
    """A family P0 + m N: P0 (n + 1,) and the numerators' vertices N (V, n + 1), delta form,
    lowest power first, with the coefficients of their allowances."""

    p0: np.ndarray
    extra0: np.ndarray
    n: np.ndarray
    extran: np.ndarray
    # a schedule's first-order term hf * dQ/df at the fraction's midpoint, of P0 and of each
    # vertex's numerator, with the magnitudes its rounding is bounded against (None: none)
    g0: np.ndarray | None = None
    ag0: np.ndarray | None = None
    gn: np.ndarray | None = None
    agn: np.ndarray | None = None


@dataclass(frozen=True)
class DiskMultiplier:
    """Every complex gain f of a disk margin's disk: the disk with diameter [lo, hi] on the real
    axis (0 < lo <= 1 <= hi < inf)."""

    lo: float
    hi: float

    def distance(self, p, nv, th_hi, need):
        """A lower bound on |p + f N| over f in the disk and N in the polygon ``nv`` (per
        column): |f| >= lo, and -p/f fills the disk with centre
        -p c / (c^2 - r^2) and radius |p| r / (c^2 - r^2) (c, r the disk's centre and radius)."""
        c, r = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo)
        den = c * c - r * r
        centre = -p * (c / den)
        radius = np.abs(p) * (r / den) * (1.0 + 1e-12)
        return np.maximum(0.0, _hull_distance(nv - centre[None, :]) - radius) * self.lo * (1.0 - 1e-12)

    @property
    def largest(self) -> float:
        """The largest |f| of the disk."""
        return self.hi


ARC_STEP = 0.02  # rad between the points a delay's arc of rotations is checked at


@dataclass(frozen=True)
class DelayMultiplier:
    """Every rotation e^{-j theta tau / Ts} of a delay tau up to ``samples`` sample times."""

    samples: float

    def distance(self, p, nv, th_hi, need):
        """A lower bound on |p + m N| over the rotations m = e^{-j phi}, 0 <= phi <= theta_hi
        tau / Ts, and N in the polygon ``nv`` (per column): the
        distance from the polygon to the arc -p e^{j phi}, checked at points ARC_STEP apart
        at most, less the arc's farthest point from them (only where neither the polygon's
        distance from the whole circle |p| nor the arc's from a disc around it reaches ``need``)."""
        phi = np.minimum(2.0 * math.pi, th_hi * self.samples * (1.0 + 1e-12))
        radius = np.abs(p)
        # first the whole circle |m N| = |p|: the polygon lies between its distance from 0 and its
        # farthest vertex, so it is at least that far from the circle
        near, far = _hull_distance(nv), np.max(np.abs(nv), axis=0) * (1.0 + 1e-12)
        out = np.maximum(0.0, np.maximum(near * (1.0 - 1e-12) - radius, radius - far))
        # then the arc against a disc around the polygon (centre the vertices' mean): the exact
        # distance from that centre to the arc, less the disc's radius
        todo = np.nonzero(out <= need)[0]
        if len(todo):
            cn = np.mean(nv[:, todo], axis=0)
            spread = np.max(np.abs(nv[:, todo] - cn[None, :]), axis=0) * (1.0 + 1e-12)
            start = np.angle(-p[todo])
            within = (np.mod(np.angle(cn) - start, 2.0 * math.pi) <= phi[todo]) | (phi[todo] >= 2.0 * math.pi)
            ends = np.minimum(np.abs(cn + p[todo]), np.abs(cn + p[todo] * np.exp(1j * phi[todo])))
            to_arc = np.where(within, np.abs(np.abs(cn) - radius[todo]), ends) * (1.0 - 1e-12)
            out[todo] = np.maximum(out[todo], to_arc - spread)
        # sampled only where it can succeed: the member m = 1 (phi = 0) is farther than need
        todo = np.nonzero((out <= need) & (_hull_distance(p[None, :] + nv) > need))[0]
        if len(todo):
            k = int(math.ceil(float(np.max(phi[todo])) / ARC_STEP)) + 1
            step = phi[todo] / max(1, k - 1)
            pts = -p[None, todo] * np.exp(1j * (np.arange(k)[:, None] * step[None, :]))  # (k, todo)
            d = _hull_distance((nv[:, None, todo] - pts[None, :, :]).reshape(nv.shape[0], k * len(todo)))
            d = d.reshape(k, len(todo)).min(axis=0) - radius[todo] * step * 0.5 * (1.0 + 1e-9)
            out[todo] = np.maximum(0.0, d)
        return out

    largest = 1.0  # |m| of every rotation


def _fit(x: np.ndarray, n: int) -> np.ndarray:
    """Coefficients ``x`` (lowest power first) padded with zeros to ``n``."""
    return np.pad(np.asarray(x, dtype=float), (0, n - len(x)))


def _abs_bound(c) -> float:
    """An upper bound on |c| for an exact coefficient (a fraction, or an FPoly in f over
    0 <= f <= 1: the sum of its coefficients' magnitudes)."""
    v = sum(abs(x) for x in c.c) if isinstance(c, FPoly) else abs(Fraction(c))
    return math.nextafter(float(v), math.inf)


# ---- the search ----

@dataclass
class _Case:
    """One combination of the discrete values: a tissue law (or population member), a velocity
    damping, a delay, and the values of the discrete parameters."""

    model: str
    variant: str
    fixed: dict  # discrete tissue parameter values (a population member's: all)
    velocity_damping: float | None  # None: a continuous side of the box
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
    kvs = kv.values or (kv.lo,)
    if not kv.values and kv.hi > kv.lo:  # a range: a continuous side of the box (the plant's structure)
        cont_other = cont_other + [kv]
        kvs = (None,)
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
                                  + [f"Kv = {v:g}" if v is not None else f"Kv = {kv.lo:g}-{kv.hi:g}", f"delay {dly}"]
                                  + [f"{r.name} = {r.lo:g}" for r in extra])
                out.append(_Case(model, variant, fixed, v, dly, tissue_cont + cont_other + extra, label))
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
                   velocity_damping=one * vals.get("velocity_damping", case.velocity_damping), delay_samples=np.full(n, case.delay, dtype=np.int64),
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


@dataclass(frozen=True)
class _LoopPolys:
    """A box's loop polynomials (P0, P_lambda, P_K) at the centre of its plant structure (the
    velocity damping, a lag law's rate), and ``bounds`` (S0, S_lambda, S_K) on how far each
    coefficient moves over the box's structure (None: the structure is a point); ``weights``
    each structural direction's share, to choose the side to split."""

    polys: tuple
    bounds: tuple | None = None
    weights: dict = field(default_factory=dict)


def _centre(iv: Interval) -> tuple[float, float]:
    """(c, h): a float in the interval and a bound on every point's distance from it."""
    if iv.hi == iv.lo:
        return iv.lo, 0.0
    c = 0.5 * iv.lo + 0.5 * iv.hi
    return c, math.nextafter(max(iv.hi - c, c - iv.lo), math.inf)


class _Polys:
    """The loop polynomials of one case, per grid cell of a schedule (cell None: unscheduled)
    and plant structure, and the cell and fraction interval of a box."""

    CACHE = 4096  # plant structures kept (boxes that do not split the structure share one)

    def __init__(self, d, case: _Case):
        self.d, self.case = d, case
        self._comp, self._plant, self._loops = {}, {}, {}
        self.sched = _double_model(d).program.schedule if d.scheduled else None
        self.force = next(j for j, r in enumerate(case.continuous) if r.name == "force_n")
        self.lag = LAWS[case.model].lag
        names = [r.name for r in case.continuous]
        self.dims = {"rate": names.index(f"tissue.{self.lag}") if f"tissue.{self.lag}" in names else None,
                     "velocity_damping": names.index("velocity_damping") if "velocity_damping" in names else None}

    def structure(self, iv: dict | None) -> tuple[Interval, Interval | None]:
        """(velocity damping, rate) intervals of a box (rate = 1 / the lag's time constant)."""
        iv = iv or {}
        kv = iv["velocity_damping"] if "velocity_damping" in iv else Interval(self.case.velocity_damping)
        if self.lag is None:
            return kv, None
        lag = Interval(self.case.fixed[self.lag]) if self.lag in self.case.fixed else iv[f"tissue.{self.lag}"]
        return kv, Interval(1.0) / lag

    def _compensator(self, cell, delay: int):
        key = (cell, delay)
        if key not in self._comp:
            parts = _loop_compensator(self.d) if cell is None else _scheduled_compensator(self.d, cell)
            Dd, Dn = _compensator_polynomials(*parts)
            Ddz = _pmul(Dd, _delay_poly(delay))
            self._comp[key] = (Ddz, Dn, np.array([_abs_bound(c) for c in Ddz]), np.array([_abs_bound(c) for c in Dn]))
        return self._comp[key]

    def at(self, cell, delay: int, iv: dict | None = None) -> _LoopPolys:
        kv, rate = self.structure(iv)
        key = (cell, delay, kv.lo, kv.hi) + ((rate.lo, rate.hi) if rate is not None else ())
        if key in self._loops:
            return self._loops[key]
        (kv_c, kv_h), (rate_c, rate_h) = _centre(kv), _centre(rate) if rate is not None else (None, 0.0)
        pkey = key[2:]
        if pkey not in self._plant:
            if len(self._plant) >= self.CACHE:
                self._plant.clear()
                self._loops.clear()
            plant = plant_polynomials(kv_c, self.d.sample_time, rate_c)
            ders = plant_derivative_bounds(kv, rate, self.d.sample_time) if kv_h or rate_h else {}
            self._plant[pkey] = (plant, ders)
        (Den, Nl, NK), ders = self._plant[pkey]
        Ddz, Dn, aDdz, aDn = self._compensator(cell, delay)
        polys = (_pmul(Den, Ddz), _pmul(Nl, Dn), _pmul(NK, Dn))
        bounds, weights = None, {}
        for direction, (dDen, dNl, dNK) in ders.items():
            h = kv_h if direction == "velocity_damping" else rate_h
            part = [np.convolve(x, y) * h * (1.0 + 1e-9) for x, y in ((dDen, aDdz), (dNl, aDn), (dNK, aDn))]
            weights[direction] = float(sum(np.sum(x) for x in part))
            bounds = part if bounds is None else [_fit(a, max(len(a), len(b))) + _fit(b, max(len(a), len(b)))
                                                  for a, b in zip(bounds, part)]
        out = _LoopPolys(polys, None if bounds is None else tuple(bounds), weights)
        self._loops[key] = out
        return out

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


def _split_dimension(case: _Case, polys: "_Polys", lo, hi, splittable, cell, enc, f, iv, delay: int | None = None) -> int:
    """The side of an unproved box to halve: the force when the schedule's fraction is what
    failed (the box is proved with the fraction held at its midpoint), a side of the plant's
    structure when that is (proved with the structure held at its centre: the direction with
    the largest share), else the side whose collapse narrows the box's loops in (a, b) the
    most (ties: the widest). ``enc``: the box's enclosure (its gains scaled, for a bound's
    re-proof), ``delay`` the delay proved (default the case's)."""
    lp = polys.at(cell, case.delay if delay is None else delay, iv)
    if f is not None and f.hi > f.lo and splittable[polys.force]:
        if exclusion(_corners(*lp.polys, *enc, f, lp.bounds, drop="fraction"))[0]:
            return polys.force
    if lp.bounds is not None:
        dims = [(w, polys.dims[k]) for k, w in lp.weights.items() if polys.dims[k] is not None
                and splittable[polys.dims[k]]]
        if dims and exclusion(_corners(*lp.polys, *enc, f, lp.bounds, drop="structure"))[0]:
            return max(dims)[1]
    return _narrowest(case, lo, hi, splittable)


def _narrowest(case: _Case, lo, hi, splittable) -> int:
    """The side of a box whose collapse narrows its loops in (a, b) the most (ties: the widest)."""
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
    if law.enclosure is None:
        return f"{case.model} has no linearization enclosure"
    return None


def certify(d, resolution: int = DEFAULT_RESOLUTION, progress=None, box_budget: int = BOX_BUDGET,
            mapper=None, bounds: bool = True) -> Certificate:
    """Decide whether every frozen true loop over ``d``'s uncertainty box is Schur-stable (see
    the module docstring). ``resolution``: boxes are split down to 1/resolution of the full box
    in every dimension before a part is left unproved; ``box_budget`` boxes at most per case (a
    combination of the discrete values). ``mapper(fn, jobs, say)``: runs ``fn(*job)`` for every
    job and returns the results in order (e.g. on Dask; default: here, one after the other,
    stopping at the first counterexample). ``bounds=False`` skips the proved lower bounds on the
    worst margins (they stay None: the verdict alone, for a search that asks only that). The
    verdict and every number are the same either way:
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
    reasons = []  # what the proof does not cover in every case (none left: kept for the JSON's not_covered)
    cases = _cases(spec, ranges, tissues)
    if len(cases) > MAX_CASES:
        raise SpecError(spec.source, "uncertainty", f"{len(cases)} combinations of discrete values (choices, "
                        "members, delays, velocity dampings)", f"at most {MAX_CASES} to certify one by one")
    say = progress or (lambda _msg: None)
    jobs = [(spec, case, resolution, box_budget) for case in cases]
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
            proofs.append((case, r.get("polys") or _Polys(d, case), [_Rect(*x) for x in r["rects"]]))
    fraction = sum(u["volume_fraction"] for u in unproved) / max(1, len(cases))
    verdict = "refuted" if counter is not None else "inconclusive" if unproved else "proved"
    if progress and verdict == "proved" and bounds:
        progress("bounds on the worst margins over the box")
    worst = _worst(worst_pts)
    t_bounds = time.perf_counter()
    if verdict == "proved" and bounds:
        worst.update(_proved_bounds(proofs, worst, resolution))
    t_bounds = time.perf_counter() - t_bounds
    box = {r.name: r.as_json() for r in ranges}
    if spec.uncertainty.population:
        box["tissue"] = {"members": [c.as_dict() for c in spec.uncertainty.population]}
    return Certificate(verdict=verdict, box=box, certify_sigma=spec.uncertainty.certify_sigma,
                       counterexample=counter, worst=worst, method=method, unproved=unproved,
                       unproved_fraction=float(fraction), boxes=boxes, points=points,
                       elapsed_s=time.perf_counter() - t0, resolution=resolution, reasons=reasons,
                       bounds_s=t_bounds)


def _remote_case(spec, case, resolution: int, box_budget: int) -> dict:
    """:func:`certify_case` on a worker: the design made there (once per spec and process)."""
    out = certify_case(case, resolution, box_budget, d=design_of(spec))
    out.pop("polys", None)
    return out


def _corner_units(case: "_Case") -> np.ndarray:
    """The normalized corners of a case's box (its sides of non-zero width) and its centre, last."""
    dims = len(case.continuous)
    active = np.array([r.hi > r.lo for r in case.continuous], dtype=bool)  # the others are points
    corners = np.full((2 ** int(active.sum()) + 1, dims), 0.5)
    if active.any():
        corners[:-1, active] = np.array(list(itertools.product((0.0, 1.0), repeat=int(active.sum()))))
    return corners


def corner_radius(d) -> float:
    """The largest spectral radius of the closed loop over every case's box corners and centre:
    the points :func:`certify` tries first (above 1 + REFUTE_MARGIN: it would refute there)."""
    ranges, tissues = box_of(d.spec)
    worst = 0.0
    for case in _cases(d.spec, ranges, tissues):
        corners = _corner_units(case)
        res = linear_analysis(d, _samples(case, _points(case, corners), len(corners)), margins=False)
        worst = max(worst, float(np.max(res["spectral_radius"])))
    return worst


def certify_case(case: "_Case", resolution: int, box_budget: int, d) -> dict:
    """One case of ``d``'s box (see :func:`certify`): its method entry, unproved boxes, the
    evaluated points' margins, a counterexample or None, the proved boxes (None unless the whole
    case is proved), and the boxes and points it took."""
    out = {"method": None, "unproved": [], "worst": [], "counter": None, "rects": None, "boxes": 0, "points": 0}
    keep = ("linear_stable",) + WORST_KEYS

    def note(res):
        out["worst"].append({k: res[k] for k in keep})

    dims = len(case.continuous)
    active = np.array([r.hi > r.lo for r in case.continuous], dtype=bool)  # the others are points
    corners = _corner_units(case)  # corners and centre first: a counterexample there ends the search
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
    why = _covered(d, case)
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
        lp = polys.at(cell, case.delay, iv)
        ok, _ = exclusion(_corners(*lp.polys, *enc, f, lp.bounds))
        if ok:
            proved += 1
            rects.append((lo, hi, cell, iv, enc, f))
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
        j = _split_dimension(case, polys, lo, hi, width > 1.0 / resolution, cell, enc, f, iv)
        mid = 0.5 * (lo[j] + hi[j])
        hi1, lo2 = hi.copy(), lo.copy()
        hi1[j], lo2[j] = mid, mid
        stack.extend([(lo, hi1), (lo2, hi)])
    for lo, hi in left:
        out["unproved"].append({"case": case.label, "box": {r.name: [r.lo + (r.hi - r.lo) * x, r.lo + (r.hi - r.lo) * y]
                                                            for r, x, y in zip(case.continuous, lo, hi)},
                                "volume_fraction": float(np.prod((hi - lo)[active])),
                                "why": "not proved at this resolution"})
    structure = [name for name, on in (("lag rate", polys.lag is not None),
                                       ("velocity damping", polys.dims["velocity_damping"] is not None)) if on]
    out["method"] = {"case": case.label, "theorem": "zero exclusion and the argument principle on the affine "
                     "family over interval enclosures of (g lambda_tilde, g K_tilde)" +
                     (f", the plant's dependence on its {' and '.join(structure)} bounded by ball arithmetic on "
                      "its ZOH and the ZOH's derivative" if structure else ""),
                     "verdict": "proved" if not left else "inconclusive", "boxes_proved": proved}
    out["rects"] = None if left else rects
    out["polys"] = polys  # the bounds' checks reuse its cache here (a worker's result leaves it behind)
    return out


def _counterexample(case: _Case, vals: dict, radius: float) -> dict:
    law = LAWS[case.model]
    tissue = {"model": case.model, **{k: float(case.fixed[k]) if k in case.fixed else float(vals[f"tissue.{k}"][0])
                                      for k in law.parameters}}
    if law.variants and case.variant != law.variants[0]:
        tissue["damping_exponent"] = case.variant
    return {"tissue": tissue, "force_n": float(vals["force_n"][0]), "robot_gain": float(vals["robot_gain"][0]),
            "velocity_damping": float(vals["velocity_damping"][0]) if "velocity_damping" in vals
            else case.velocity_damping, "delay_samples": case.delay, "spectral_radius": radius}


WORST_KEYS = ("gain_margin_db", "gain_margin_low_db", "delay_margin_samples", "disk_alpha")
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


@dataclass
class _Rect:
    """A proved box (unit coordinates lo, hi of its case) and what its proof used."""

    lo: np.ndarray
    hi: np.ndarray
    cell: object
    iv: dict
    enc: tuple
    f: object
    depth: int = 0  # halvings of the box the search proved it comes from
    cover: np.ndarray | None = None  # the edges of its last proof's frequency cover (the next one starts there)


BOUND_BOXES = 2000  # boxes the bounds' re-proofs may split into (over all of them)
BOUND_DEPTH = 3  # halvings of one proved box in the re-proofs
BOUND_TOLERANCE = 2.0 ** -10  # a gain margin's lower bound is found to this fraction of its upper one
BOUND_COVER = 20_000  # theta intervals of one re-proof's cover (the search's is COVER_BUDGET)


def _reproved(case, polys, pieces: list, gains: Interval, delay: int, budget: list, resolution: int,
              multiplier=None) -> bool:
    """Whether the boxes ``pieces`` (a partition of one proved box) are proved again with their
    loop gains times ``gains``, ``delay`` samples (and the loop numerator times every m of a
    ``multiplier``'s set, :func:`exclusion`), each that is not halved (the side
    :func:`_split_dimension` picks; at most BOUND_DEPTH halvings of the proved box, down to
    1/resolution, while ``budget`` lasts). The halves stay in ``pieces`` (still a partition)
    for the next question."""
    active = np.array([r.hi > r.lo for r in case.continuous], dtype=bool)
    stack = list(pieces)
    pieces.clear()
    ok = True
    while stack:
        r = stack.pop()
        if not ok:
            pieces.append(r)
            continue
        l_t, k_t, g = r.enc
        lp = polys.at(r.cell, delay, r.iv)
        keep = []
        if exclusion(_corners(*lp.polys, l_t, k_t, g * gains, r.f, lp.bounds, split=multiplier is not None),
                     budget=BOUND_COVER, multiplier=multiplier, start=r.cover, keep=keep)[0]:
            r.cover = np.append(keep[0][:-1:2], math.pi)  # coarsened: the covers do not only grow
            pieces.append(r)
            continue
        width = (r.hi - r.lo) * active
        if budget[0] <= 0 or r.depth >= BOUND_DEPTH or np.max(width, initial=0.0) <= 1.0 / resolution:
            ok = False
            pieces.append(r)
            continue
        budget[0] -= 1
        j = _split_dimension(case, polys, r.lo, r.hi, width > 1.0 / resolution, r.cell, (l_t, k_t, g * gains), r.f,
                             r.iv, delay)
        mid = 0.5 * (r.lo[j] + r.hi[j])
        for lo, hi in ((r.lo, np.where(np.arange(len(r.hi)) == j, mid, r.hi)),
                       (np.where(np.arange(len(r.lo)) == j, mid, r.lo), r.hi)):
            iv = _intervals(case, lo, hi)
            cell, f = polys.cell(iv)
            stack.append(_Rect(lo, hi, cell, iv, _enclose(case, iv), f, r.depth + 1, r.cover))
    return ok


def _lowest(boxes, top: float, proved) -> float:
    """The largest v in [0, top] (to BOUND_TOLERANCE of top) with ``proved(box, v)`` for every
    box, v = 0 taken as proved: box by box, a box proved at the current bound leaves it, one
    that is not lowers it by doubling steps to a value it is proved at and bisection between."""
    best, tol = top, top * BOUND_TOLERANCE
    for box in boxes:
        if proved(box, best):
            continue
        hi, step = best, tol
        while hi - step > 0.0 and not proved(box, hi - step):
            hi, step = hi - step, 2.0 * step
        lo = max(0.0, hi - step)
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if proved(box, mid) else (lo, mid)
        best = lo
    return best


def _nyquist_below_one(case, polys, pieces: list) -> bool:
    """Whether |L(-1)| < 1 on every loop of the boxes (then no rotation at the Nyquist
    frequency brings a delayed loop's curve across -1): |N(-2)| + its allowance below
    |P0(-2)| less its own, at delta = -2."""
    for r in pieces:
        l_t, k_t, g = r.enc
        lp = polys.at(r.cell, case.delay, r.iv)
        sp = _corners(*lp.polys, l_t, k_t, g, r.f, lp.bounds, split=True)
        pw = (-2.0) ** np.arange(len(sp.p0))
        slack = _evaluation_slack(len(sp.p0))  # one degree more than the polynomial's: as conservative as before
        p_lo = abs(sp.p0 @ pw) - np.abs(sp.p0) @ np.abs(pw) * slack - sp.extra0 @ np.abs(pw)
        n_hi = np.max(np.abs(sp.n @ pw) + (np.abs(sp.n) @ np.abs(pw)) * slack + sp.extran @ np.abs(pw))
        if not n_hi < p_lo:
            return False
    return True


def _proved_bounds(proofs, worst, resolution: int) -> dict:
    """Lower bounds on the worst margins over a proved box, each the largest value at which
    every box is proved again (split where it has to be, :func:`_reproved`; :func:`_lowest`):
    a loop gain k on every loop of the box scales (a, b) by k, so the box proved with its gain
    range multiplied by [1, k] (by [1/k, 1] for gains below 1) has a gain margin of at least k
    (lower gain margin: 1/k); proved with every gain of the disk of alpha (skew 0) on its loop
    numerator, a disk margin of at least alpha; with every rotation e^{-j theta tau / Ts}, tau up
    to t samples, a delay margin of at least t (and of at least min(t, 1) unless |L(-1)| < 1 is
    shown: the delay margin's Nyquist candidate). Extra whole samples of delay: every box proved
    with the case's delay plus e, e = 1, 2, ..."""
    out = {}
    budget = [BOUND_BOXES]
    boxes = [(case, polys, [rect]) for case, polys, rects in proofs for rect in rects]

    def gains(db, up):
        k = 10.0 ** (db / 20.0)
        return Interval(1.0, math.nextafter(k, math.inf)) if up else Interval(math.nextafter(1.0 / k, 0.0), 1.0)

    def disk(alpha):
        lo, hi = DiskMargin.of(alpha, 0.0, None).gain
        return DiskMultiplier(math.nextafter(lo, 0.0), math.nextafter(hi, math.inf))

    one = Interval(1.0)
    questions = {
        "gain_margin_db": lambda box, v: _reproved(*box, gains(v, True), box[0].delay, budget, resolution),
        "gain_margin_low_db": lambda box, v: _reproved(*box, gains(v, False), box[0].delay, budget, resolution),
        "disk_alpha": lambda box, v: _reproved(*box, one, box[0].delay, budget, resolution, disk(v)),
        "delay_margin_samples": lambda box, v: _reproved(*box, one, box[0].delay, budget, resolution,
                                                         DelayMultiplier(v * (1.0 + 1e-12))),
    }
    for key, proved in questions.items():
        top = worst[key]["upper"]
        if top is None or not top > 0:
            continue
        if key == "disk_alpha":
            top = min(top, 1.999)  # the disk's gain interval stays bounded
        best = _lowest(boxes, top, lambda box, v: v <= 0.0 or proved(box, v))
        if key == "delay_margin_samples" and best > 1.0 and not all(_nyquist_below_one(*box) for box in boxes):
            best = 1.0
        out[key] = {"upper": worst[key]["upper"], "lower": best}
    extra = 0
    for e in range(1, MAX_EXTRA_DELAY + 1):
        if not all(_reproved(case, polys, pieces, one, case.delay + e, budget, resolution)
                   for case, polys, pieces in boxes):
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
            "resolution": cert.resolution, "elapsed_s": cert.elapsed_s, "bounds_elapsed_s": cert.bounds_s}
