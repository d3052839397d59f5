"""Small numerical building blocks shared by the stages: read-only arrays, the matrix
exponential in delta form (docs/method.md, "Plant and ZOH")."""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np


def frozen(a) -> np.ndarray:
    """A float copy of ``a`` that cannot be written (designs are immutable)."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def squarings(norm):
    """The scaling 2^-s of the series: the smallest s >= 0 with norm / 2^s <= 1/2, exactly (from
    the binary exponent of 2 norm = m 2^e, m in [1/2, 1): s = e, or e - 1 when m is 1/2); an int,
    or an int array for an array of norms."""
    m, e = np.frexp(2.0 * np.asarray(norm, dtype=float))
    s = np.where(np.asarray(norm) > 0, np.maximum(0, e - (m == 0.5)), 0)
    return int(s) if s.ndim == 0 else s.astype(int)


def expm_minus_identity(M, s: int | None = None):
    """expm(M) - I, accurate even where expm(M) is close to I (fast sampling).

    Matrix exponential in CasADi by scaling and squaring of the Taylor series
    (eq. 26): ``casadi.expm`` needs a plugin the PyPI wheel lacks. M is scaled by 2^-s
    so that its infinity norm is at most 1/2; D = sum_{k>=1} X^k / k! is summed to
    order 20 (truncation below 1e-25 relative) and squared s times as
    (I + D)^2 - I = 2 D + D^2, never forming I + D, so entries like
    exp(-Kv Ts) - 1 keep their relative accuracy.

    ``M`` is numeric (DM or array) or symbolic (SX, then ``s`` must be given): the same
    arithmetic serves one matrix and, as a mapped CasADi function, a batch of them.
    """
    symbolic = isinstance(M, ca.SX)
    M = M if symbolic else ca.DM(M)
    n = M.shape[0]
    if s is None:
        s = squarings(float(ca.norm_inf(M)))
    X = M / 2.0**s
    zero, eye = (ca.SX.zeros, ca.SX.eye) if symbolic else (ca.DM.zeros, ca.DM.eye)
    D = zero(n, n)
    term = eye(n)
    for k in range(1, 21):
        term = ca.mtimes(term, X) / k
        D = D + term
    for _ in range(s):
        D = 2 * D + ca.mtimes(D, D)
    return D


def zoh(A, B, sample_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-order hold: expm([[A, B], [0, 0]] Ts) = [[Phi, Gamma], [0, I]].

    The one discretization of hcsynth: the design plant and the simulated robot axis
    both use it. Returns Phi, Gamma and Phi - I (the latter accurate to its own
    relative precision).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    D = np.array(expm_minus_identity(M * sample_time))
    return np.eye(n) + D[:n, :n], D[:n, n:], D[:n, :n]


@functools.lru_cache(maxsize=64)
def _zoh_function(n: int, m: int, s: int) -> ca.Function:
    A, B, ts = ca.SX.sym("A", n, n), ca.SX.sym("B", n, m), ca.SX.sym("ts")
    M = ca.vertcat(ca.horzcat(A, B), ca.SX.zeros(m, n + m)) * ts
    D = expm_minus_identity(M, s)
    return ca.Function("zoh", [A, B, ts], [D[:n, :n], D[:n, n:]])


def zoh_batch(A: np.ndarray, B: np.ndarray, sample_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`zoh` of a stack of systems A (N, n, n), B (N, n, m): Phi, Gamma, Phi - I, the
    same numbers as one by one (each system keeps the scaling it would choose alone)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    N, n, m = B.shape
    rows = np.abs(np.concatenate([A, B], axis=2)).sum(axis=2).max(axis=1) * sample_time
    svals = squarings(rows)
    D, G = np.empty((N, n, n)), np.empty((N, n, m))
    for s in np.unique(svals):
        sel = np.nonzero(svals == s)[0]
        f = _zoh_function(n, m, int(s)).map(len(sel))
        # CasADi maps over horizontally stacked columns: A_i as (n, n) blocks side by side
        Ds, Gs = f(A[sel].transpose(1, 0, 2).reshape(n, -1), B[sel].transpose(1, 0, 2).reshape(n, -1), sample_time)
        D[sel] = np.array(Ds).reshape(n, len(sel), n).transpose(1, 0, 2)
        G[sel] = np.array(Gs).reshape(n, len(sel), m).transpose(1, 0, 2)
    return np.eye(n) + D, G, D


def exact_array(a) -> np.ndarray:
    """A float array (or number) as an object array of exact fractions: numpy's operators then
    compute in rational arithmetic."""
    from fractions import Fraction

    arr = np.asarray(a, dtype=float)
    return np.vectorize(Fraction, otypes=[object])(arr) if arr.ndim else np.array(Fraction(float(arr)), dtype=object)


def _bareiss_det(M: list) -> int:
    """The determinant of an integer matrix, exactly (Bareiss's fraction-free elimination)."""
    M = [row[:] for row in M]
    n = len(M)
    sign, prev = 1, 1
    for k in range(n - 1):
        if M[k][k] == 0:
            swap = next((i for i in range(k + 1, n) if M[i][k] != 0), None)
            if swap is None:
                return 0
            M[k], M[swap] = M[swap], M[k]
            sign = -sign
        for i in range(k + 1, n):
            for j in range(k + 1, n):
                M[i][j] = (M[i][j] * M[k][k] - M[i][k] * M[k][j]) // prev
        prev = M[k][k]
    return sign * M[n - 1][n - 1]


def exact_solve_component(A: list, b: list, i: int):
    """x[i] of A x = b (fractions), exactly: Cramer's rule on the rows scaled to integers."""
    from fractions import Fraction

    rows = []
    for row, rhs in zip(A, b):
        den = math.lcm(*(v.denominator for v in row), rhs.denominator)
        rows.append(([int(v * den) for v in row], int(rhs * den)))
    M = [r for r, _ in rows]
    det = _bareiss_det(M)
    if det == 0:
        raise ZeroDivisionError("singular matrix")
    Mi = [r[:i] + [rhs] + r[i + 1:] for r, rhs in rows]
    return Fraction(_bareiss_det(Mi), det)


def finite_or_none(v) -> float | None:
    """A number as a float, or None when it is absent, NaN or infinite (JSON has neither)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def exact_charpoly(A) -> list:
    """The characteristic polynomial det(s I - A) of a square matrix of exact fractions (floats
    are read exactly; any other entries, e.g. polynomials, need only + and *), by Berkowitz's
    division-free algorithm: its coefficients, highest power first (monic)."""
    from fractions import Fraction

    def exact(v):
        return Fraction(float(v)) if isinstance(v, (float, int, np.floating, np.integer)) else v

    M = [[exact(v) for v in row] for row in np.asarray(A, dtype=object)]
    n = len(M)
    if n == 0:
        return [Fraction(1)]
    poly = [Fraction(1), -M[0][0]]  # of the leading 1x1 block
    for k in range(1, n):
        # the Toeplitz column of block k: 1, -a_kk, -R C, -R A C, ... (R row, C column, A the leading k x k)
        R, C = M[k][:k], [M[i][k] for i in range(k)]
        col = [Fraction(1), -M[k][k]]
        v = C
        for _ in range(k):
            col.append(-sum(r * x for r, x in zip(R, v)))
            v = [sum(M[i][j] * v[j] for j in range(k)) for i in range(k)]
        poly = [sum(col[i - j] * poly[j] for j in range(len(poly)) if 0 <= i - j < len(col)) for i in range(k + 2)]
    return poly


class Interval:
    """A closed interval [lo, hi] of reals with outward rounding: every operation's result
    contains the exact result for every pair of points of its operands (each bound moved out
    by one ulp after the rounded operation; exp and log, within 1 ulp in CPython's libm, by
    four). For the enclosures certification rests on."""

    __slots__ = ("lo", "hi")

    def __init__(self, lo: float, hi: float | None = None):
        hi = lo if hi is None else hi
        if not (lo <= hi) or math.isnan(lo) or math.isnan(hi):
            raise ValueError(f"an interval needs lo <= hi, not [{lo}, {hi}]")
        self.lo, self.hi = float(lo), float(hi)

    def __repr__(self) -> str:
        return f"Interval({self.lo!r}, {self.hi!r})"

    @staticmethod
    def _out(lo: float, hi: float, ulps: int = 1) -> "Interval":
        for _ in range(ulps):
            lo, hi = math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)
        return Interval(lo, hi)

    @staticmethod
    def of(v) -> "Interval":
        return v if isinstance(v, Interval) else Interval(float(v))

    def __add__(self, o):
        o = Interval.of(o)
        return Interval._out(self.lo + o.lo, self.hi + o.hi)

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o):
        return self + (-Interval.of(o))

    def __mul__(self, o):
        o = Interval.of(o)
        p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        return Interval._out(min(p), max(p))

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = Interval.of(o)
        if o.lo <= 0.0 <= o.hi:
            raise ZeroDivisionError("an interval divisor containing 0")
        q = (self.lo / o.lo, self.lo / o.hi, self.hi / o.lo, self.hi / o.hi)
        return Interval._out(min(q), max(q))

    def exp(self) -> "Interval":
        return Interval._out(math.exp(self.lo), math.exp(self.hi), 4)

    def log(self) -> "Interval":
        if not self.lo > 0.0:
            raise ValueError("log of an interval reaching 0")
        return Interval._out(math.log(self.lo), math.log(self.hi), 4)

    def __pow__(self, o):
        """x ** y for x > 0: exp(y log x)."""
        return (Interval.of(o) * self.log()).exp()

    def contains(self, v: float) -> bool:
        return self.lo <= v <= self.hi


_U = 2.0 ** -53  # unit roundoff of double (round to nearest)
_ETA = 1e-300  # an absolute allowance per operation for underflow (far below any entry certify meets)


def _up(r: np.ndarray, terms: int) -> np.ndarray:
    """A non-negative quantity computed in floats from ``terms`` non-negative operations, moved
    up past its rounding: the exact value is at most this."""
    return r * (1.0 + 4.0 * (terms + 4) * _U) + _ETA


class Ball:
    """A set of real matrices {X : |X - c| <= r} (elementwise), midpoint and radius, with the
    rigorous arithmetic of Rump (BIT 39, 1999) in round to nearest: every operation's result
    contains the exact result for every pair of members of its operands (rounding errors
    bounded by gamma_n |.| terms and added to the radius, itself rounded up). For the
    enclosures of the ZOH over a parameter box certification rests on."""

    __slots__ = ("c", "r")

    def __init__(self, c, r=None):
        self.c = np.array(c, dtype=float)
        self.r = np.zeros_like(self.c) if r is None else np.array(r, dtype=float)
        if self.c.shape != self.r.shape or not (np.all(np.isfinite(self.c)) and np.all(self.r >= 0)):
            raise ValueError("a ball needs a finite midpoint and a non-negative radius of its shape")

    @staticmethod
    def of_interval(lo, hi) -> "Ball":
        """The smallest ball (up to rounding) containing [lo, hi] elementwise."""
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        c = 0.5 * lo + 0.5 * hi
        return Ball(c, _up(np.maximum(hi - c, c - lo), 2))

    def lo_hi(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds containing every member (rounded outward)."""
        return np.nextafter(self.c - self.r, -np.inf), np.nextafter(self.c + self.r, np.inf)

    def magnitude(self) -> np.ndarray:
        """An upper bound on |X| over the members, elementwise."""
        return _up(np.abs(self.c) + self.r, 1)

    def __add__(self, o: "Ball") -> "Ball":
        c = self.c + o.c
        return Ball(c, _up(self.r + o.r + _U * np.abs(c), 2))

    def __sub__(self, o: "Ball") -> "Ball":
        return self + Ball(-o.c, o.r)

    def scale(self, lo: float, hi: float | None = None) -> "Ball":
        """Every member times every scalar of [lo, hi] (one number: exactly it)."""
        s = Ball.of_interval(lo, lo if hi is None else hi)
        sc, sr = float(s.c), float(s.r)
        c = sc * self.c
        return Ball(c, _up(abs(sc) * self.r + sr * (np.abs(self.c) + self.r) + _U * np.abs(c), 3))

    def __matmul__(self, o: "Ball") -> "Ball":
        n = self.c.shape[-1]
        c = self.c @ o.c
        ac = np.abs(self.c)
        r = ac @ o.r + self.r @ (np.abs(o.c) + o.r) + (2.0 * (n + 2) * _U) * (ac @ np.abs(o.c))
        return Ball(c, _up(r, 2 * n + 4))

    def norm_inf(self) -> float:
        """An upper bound on the infinity norm of every member."""
        return float(np.max(_up(np.sum(np.abs(self.c) + self.r, axis=-1), self.c.shape[-1] + 1)))


TAYLOR_REMAINDER = 1e-40  # the series is summed until its remainder bound is below this


def ball_expm_minus_identity(X: Ball) -> Ball:
    """A ball containing expm(M) - I for every member M of ``X`` (square): the Taylor series of
    :func:`expm_minus_identity` in ball arithmetic on X / 2^s (s as there, exact), its remainder
    bound nu^(N+1) / (N+1)! / (1 - nu / (N+2)) (nu >= the norm of every member) added to every
    entry, squared s times as 2 D + D^2."""
    nu = X.norm_inf()
    if not math.isfinite(nu):
        raise ValueError("a ball with an infinite norm")
    s = squarings(nu)
    Y = Ball(X.c / 2.0 ** s, X.r / 2.0 ** s)
    nu = _up(np.array(nu / 2.0 ** s), 1).item()
    term = Y
    D = Y
    k, bound = 1, nu
    while True:
        bound_next = bound * nu / (k + 1)
        tail = bound_next / (1.0 - nu / (k + 2))
        if tail <= TAYLOR_REMAINDER or k >= 60:
            break
        k += 1
        term = (term @ Y).scale(1.0 / k * (1.0 - 2 * _U), 1.0 / k * (1.0 + 2 * _U))
        D = D + term
        bound = bound_next
    tail = _up(np.array(tail), 4).item()
    D = Ball(D.c, _up(D.r + tail, 1))
    for _ in range(s):
        D = D.scale(2.0) + D @ D
    return D
