"""Stability margins of the loop broken at the plant input (docs/method.md, "Margins").

The compensator D(z) from y to u is the AOB with the steady-state gain K and the
feedback u = -[L 1] xa (r = 0). With w(k) = xa(k-1):

    w(k+1) = M w(k) + K y(k),      M = (I - K C_a)(Phi_a - Gamma_a [L 1])
    u(k)   = -([L 1] M w(k) + [L 1] K y(k))

so u = -D(z) y with D(z) = [L 1] M (zI - M)^-1 K + [L 1] K, and the loop (negative
feedback convention) is L(z) = g z^-d D(z) G(z), G(z) = C (zI - Phi)^-1 Gamma, with g a
gain on the plant input (1: nominal) and d samples of loop delay (0: nominal). The
plant may be another than the one designed on (robustness: the true tissue).

Every figure is judged by the eigenvalues of the sampled closed loop (:meth:`Loop.closed_loop_matrix`);
the frequency response only proposes where to look. Reported (:class:`Margins`):

- ``stable`` and the ``spectral_radius`` of the closed loop; an unstable loop has no margin
  (NaN), only the gain intervals on which it would be stable;
- the gain interval [k_low, k_high]: the factors on the loop gain between which the closed
  loop stays stable, the interval containing 1. Its candidate edges are the critical gains
  1/|L| at the phase crossovers (and the Nyquist frequency); every interval between two is
  classified by the eigenvalues at a gain inside it, and the edges of the one containing 1
  are checked by the eigenvalues just inside and just outside (else found by an eigenvalue
  scan). ``gain_margin_db`` = 20 log10 k_high, ``gain_margin_low_db`` = -20 log10 k_low;
  ``gain_intervals`` lists every stable interval (a loop may be stable on several);
- the phase margin: the smallest phase change, of either sign, that puts a gain crossover
  on -1 (min over the crossovers of |180 + angle L| wrapped to [0, 180]): never negative for a
  stable loop;
- the delay margin: the smallest extra delay that brings a gain crossover to -180 degrees,
  min over crossovers of ((angle L + 180) mod 360) / w, with the Nyquist frequency included
  (where |L(-1)| > 1 and L(-1) > 0 one sample flips its sign: a lag of Ts); and the integer
  delay margin ``delay_margin_int``: the most extra whole samples for which the closed loop
  and every shorter one are stable (eigenvalues), at most :data:`DELAY_SCAN_LIMIT`;
- the modulus margin: min |1 + L| up to Nyquist, refined around the grid's minima.

The frequency response is evaluated in delta form: z - 1 = expm1(j w Ts) against Phi - I and
M - I, so the loop's poles near z = 1 (the plant integrator and the active state) do not
cancel digits at low frequency, where a type-2 loop's phase sits on -180 degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

DELAY_SCAN_LIMIT = 64  # extra samples the integer delay margin is checked up to (beyond: a lower bound)
EDGE_CHECK = 1e-4  # relative: a gain edge is checked at k (1 -+ EDGE_CHECK) (0.00087 dB)
SCAN_RATIO = 1.01  # the eigenvalue scan's step in loop gain (fallback of the gain interval)
SCAN_DECADES = 6.0  # ... over this many decades either side of 1


@dataclass(frozen=True)
class DiskMargin:
    """The disk margin of skew ``sigma`` (Seiler, Packard and Gahinet, 2020): the loop stays stable
    for every simultaneous gain and phase change f in the disk {(1 + (1 - sigma)/2 d) /
    (1 - (1 + sigma)/2 d) : |d| < alpha}, alpha = 1 / max over frequency |S + (sigma - 1)/2|; the
    disk's gain interval ``gain`` [gamma_min, gamma_max] (gamma_max inf when alpha (1 + sigma) >= 2)
    and phase margin ``phase_deg``; ``rad_s`` the frequency of the maximum."""

    alpha: float
    sigma: float
    gain: tuple[float, float]
    phase_deg: float
    rad_s: float | None

    @classmethod
    def of(cls, alpha: float, sigma: float, rad_s: float | None) -> "DiskMargin":
        lo = (2.0 - alpha * (1.0 - sigma)) / (2.0 + alpha * (1.0 + sigma))
        hi = (2.0 + alpha * (1.0 - sigma)) / (2.0 - alpha * (1.0 + sigma)) if alpha * (1.0 + sigma) < 2.0 else math.inf
        # the disk's widest angle on the unit circle: cos = (1 + lo hi) / (lo + hi), -> lo as hi -> inf
        cos = lo if not math.isfinite(hi) else (1.0 + lo * hi) / (lo + hi) if lo + hi > 0 else -1.0
        phase = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
        return cls(alpha=alpha, sigma=sigma, gain=(lo, hi), phase_deg=phase, rad_s=rad_s)


@dataclass(frozen=True)
class Margins:
    stable: bool  # every closed-loop eigenvalue inside the unit circle
    spectral_radius: float  # max |eig| of the closed loop
    gain_margin_db: float  # 20 log10 k_high; inf: no upper limit; NaN: unstable loop
    phase_margin_deg: float  # inf when |L| never crosses 1; NaN: unstable loop
    gain_crossover_rad_s: float | None  # the crossover that sets the phase margin
    phase_crossover_rad_s: float | None  # the frequency of the critical gain k_high
    gain_margin_low_db: float | None  # -20 log10 k_low [dB, > 0]; None: no lower limit (or unstable)
    gain_margin_low_rad_s: float | None  # the frequency of the critical gain k_low
    gain_interval: tuple[float, float]  # (k_low, k_high) containing 1; (0, 0) when unstable
    gain_intervals: tuple[tuple[float, float], ...]  # every interval of stable loop gains found
    delay_margin_s: float  # inf when |L| never reaches 1; NaN: unstable loop
    delay_margin_samples: float
    delay_margin_rad_s: float | None  # the frequency that sets it
    delay_margin_int: float  # extra whole samples that keep it stable (inf: |L| < 1 everywhere; NaN: unstable)
    delay_margin_int_bounded: bool  # True: delay_margin_int is only a lower bound (DELAY_SCAN_LIMIT reached)
    modulus_margin: float  # min |1 + L|; NaN: unstable loop
    modulus_margin_rad_s: float | None
    gain_crossovers_rad_s: tuple[float, ...]
    phase_crossovers_rad_s: tuple[float, ...]
    disk: DiskMargin | None = None  # the disk margin (sigma = 0 unless asked); None for an unstable loop
    extra: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))  # registered figures (FIGURES)


@dataclass(frozen=True)
class Response:
    """What a margin figure is computed from: the loops, the frequency grid ``w`` [rad/s] up to
    Nyquist, the loops' response ``L`` (N, W) on it, and which loops are ``stable`` (eigenvalues)."""

    loops: "Loops"
    w: np.ndarray
    L: np.ndarray
    stable: np.ndarray


@dataclass(frozen=True)
class Figure:
    """A margin added to every report through :func:`register_margin` (docs/extending.md).

    ``name`` is its key in ``margins`` (JSON) and robustness's per-sample columns; it ends with
    its unit (``_db``, ``_deg``, ``_samples``, ``_s``, ``_rad_s``) or ``unit`` is "-".
    ``compute(response)`` returns one float per loop (NaN where undefined; it is only read for
    stable loops). Like every figure the tool prints, it must be judged by the eigenvalues of
    the sampled closed loop (``response.loops.spectral_radius``), the frequency response only
    proposing where to look. ``label`` is the design text's words, ``smaller_is_worse`` its
    direction for the worst-sample ranking, ``description`` its line in docs/method.md."""

    name: str
    unit: str
    label: str
    description: str
    compute: Callable[[Response], np.ndarray]
    smaller_is_worse: bool = True


_FIGURES: dict[str, Figure] = {}
#: every registered margin figure (read-only view; :func:`register_margin` adds to it)
FIGURES: Mapping[str, Figure] = MappingProxyType(_FIGURES)
_UNITS = ("_db", "_deg", "_samples", "_s", "_rad_s")
BUILT_IN = frozenset(Margins.__dataclass_fields__) | {"gain_interval", "stable_gain_intervals",
                                                      "delay_margin_int_samples", "delay_margin_int_is_lower_bound"}


def register_margin(fig: Figure) -> Figure:
    """Compute ``fig`` for every loop the tool reports (design, true and mismatched loops,
    robustness samples) and print it with the others: the one step adding a margin takes."""
    if not isinstance(fig, Figure):
        raise TypeError(f"register_margin takes a Figure, not {type(fig).__name__}")
    if not fig.name.isidentifier() or fig.name in _FIGURES or fig.name in BUILT_IN:
        raise ValueError(f"margin {fig.name!r}: a new identifier (built in or registered already)")
    if fig.unit != "-" and not fig.name.endswith(_UNITS):
        raise ValueError(f"margin {fig.name!r}: its name ends with its unit ({', '.join(_UNITS)}) or unit is '-'")
    _FIGURES[fig.name] = fig
    return fig


def rank(m: Margins, key: str) -> float:
    """A margin for ranking loops worst first: -inf for an unstable loop (it has none)."""
    return getattr(m, key) if m.stable else -math.inf


def compensator_matrix(Phi_a, Gamma_a, C_a, L_aug, K) -> np.ndarray:
    """M = (I - K C_a)(Phi_a - Gamma_a [L 1]): the AOB's own dynamics with r = 0."""
    m = Phi_a.shape[0]
    return (np.eye(m) - K @ C_a) @ (Phi_a - Gamma_a @ L_aug)


def compensator_delta(Phi_a_minus_I, Gamma_a, C_a, L_aug, K) -> np.ndarray:
    """M - I = (I - K C_a)(Phi_a - I - Gamma_a [L 1]) - K C_a, from the accurate Phi_a - I."""
    m = Phi_a_minus_I.shape[0]
    return (np.eye(m) - K @ C_a) @ (Phi_a_minus_I - Gamma_a @ L_aug) - K @ C_a


MODAL_COND_MAX = 1e6  # the eigenvector condition number up to which the compensator is evaluated modally


def _tf_rows(A_minus_I, B, C, D, delta: np.ndarray, chunk: int = 32) -> np.ndarray:
    """C (zI - A)^-1 B + D of R systems (A - I (R, n, n), B (R, n, 1), C (R, 1, n), D (R,)),
    each at its own points given as delta = z - 1 (R, W); rows in chunks to bound the memory."""
    R, n = A_minus_I.shape[0], A_minus_I.shape[1]
    out = np.empty(delta.shape, dtype=complex)
    eye = np.eye(n)
    for a in range(0, R, chunk):
        b = min(R, a + chunk)
        mats = delta[a:b, :, None, None] * eye - A_minus_I[a:b, None]
        rhs = np.broadcast_to(B[a:b, None].astype(complex), mats.shape[:-1] + (1,))
        out[a:b] = (C[a:b, None] @ np.linalg.solve(mats, rhs))[:, :, 0, 0] + D[a:b, None]
    return out


def charpoly(A: np.ndarray) -> np.ndarray:
    """Coefficients (highest power first) of det(zI - A) for a stack of matrices (..., n, n),
    by the Faddeev-LeVerrier recursion."""
    n = A.shape[-1]
    eye = np.broadcast_to(np.eye(n), A.shape)
    c = np.zeros(A.shape[:-2] + (n + 1,))
    c[..., 0] = 1.0
    Mk = np.zeros_like(A)
    for k in range(1, n + 1):
        Mk = A @ Mk + c[..., k - 1, None, None] * eye
        c[..., k] = -np.trace(A @ Mk, axis1=-2, axis2=-1) / k
    return c


def horner(coef: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Polynomials ``coef`` (N, n+1, highest power first) at points ``z`` (N, W), complex."""
    out = np.broadcast_to(coef[:, :1], z.shape).astype(complex)
    for j in range(1, coef.shape[1]):
        out = out * z + coef[:, j:j + 1]
    return out


def _delta(w, ts: float) -> np.ndarray:
    """z - 1 = exp(j w Ts) - 1, without cancellation at low frequency."""
    x = np.asarray(w, dtype=float) * ts
    return -2.0 * np.sin(0.5 * x) ** 2 + 1j * np.sin(x)


@dataclass(frozen=True)
class Loops:
    """N loops sharing one compensator (M, K, [L 1]), or each with its own (M (N, m, m), K
    (N, m, 1), La (N, 1, m): a scheduled controller frozen at each loop's set-point): loop i
    has the plant (Phi[i], Gamma[i], C), the gain ``gain[i]`` on its input and ``delay[i]``
    samples of delay. ``D`` (Phi - I) and ``M_minus_I`` (M - I) are the accurate delta forms
    (formed from Phi and M when not given). G(z) is evaluated in delta form as num/den with
    den = det(delta I - D) and num = det(delta I - D + Gamma C) - den."""

    M: np.ndarray
    K: np.ndarray
    La: np.ndarray
    Phi: np.ndarray  # (N, n, n)
    Gamma: np.ndarray  # (N, n)
    C: np.ndarray  # (n,)
    ts: float
    gain: np.ndarray  # (N,)
    delay: np.ndarray  # (N,) int
    D: np.ndarray | None = None  # (N, n, n): Phi - I
    M_minus_I: np.ndarray | None = None

    @classmethod
    def of(cls, loop: "Loop") -> "Loops":
        return cls(M=loop.M, K=loop.K, La=loop.La, Phi=loop.Phi[None], Gamma=loop.Gamma[None, :, 0],
                   C=loop.C[0], ts=loop.ts, gain=np.array([float(loop.gain)]), delay=np.array([int(loop.delay)]),
                   D=None if loop.Phi_minus_I is None else loop.Phi_minus_I[None], M_minus_I=loop.M_minus_I)

    def __len__(self) -> int:
        return self.Phi.shape[0]

    @property
    def batched(self) -> bool:
        """True when every loop has its own compensator."""
        return np.ndim(self.M) == 3

    def compensator(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, K, [L 1]) of loop i."""
        return (self.M[i], self.K[i], self.La[i]) if self.batched else (self.M, self.K, self.La)

    def _cache(self, key, make):
        value = self.__dict__.get(key)
        if value is None:
            value = make()
            object.__setattr__(self, key, value)
        return value

    @property
    def _polys(self):
        def make():
            D = self.Phi - np.eye(self.Phi.shape[1]) if self.D is None else self.D
            den = charpoly(D)
            num = charpoly(D - self.Gamma[:, :, None] * self.C[None, None, :]) - den
            return num, den
        return self._cache("_polys_value", make)

    @property
    def _mdelta(self):
        return self._cache("_mdelta_value", lambda: (self.M - np.eye(self.M.shape[-1]) if self.M_minus_I is None
                                                     else self.M_minus_I))

    @property
    def _modal(self):
        """The compensator D(z) = [L 1] M (zI - M)^-1 K + [L 1] K as partial fractions in delta
        form, feed + sum_i res_i / (delta - mu_i) with mu the eigenvalues of M - I, for every loop
        whose eigenvectors are well conditioned: (mu (N', m), res (N', m), feed (N',), ok (N',)),
        one row for a shared compensator, ``ok`` where the fractions hold (elsewhere a linear solve
        per point). m divisions a point instead of a solve."""
        def make():
            Md = self._mdelta if self.batched else self._mdelta[None]
            M, K, La = (self.M, self.K, self.La) if self.batched else (self.M[None], self.K[None], self.La[None])
            with np.errstate(all="ignore"):
                mu, V = np.linalg.eig(Md)
                ok = np.all(np.isfinite(mu), axis=1) & np.all(np.isfinite(V), axis=(1, 2))
                cond = np.full(len(ok), np.inf)
                if ok.any():
                    cond[ok] = np.linalg.cond(V[ok])
            ok &= cond <= MODAL_COND_MAX
            res = np.zeros(mu.shape, dtype=complex)
            if ok.any():
                left = ((La[ok] @ M[ok]) @ V[ok])[:, 0, :]
                right = np.linalg.solve(V[ok], K[ok].astype(complex))[:, :, 0]
                res[ok] = left * right
            feed = (La @ K)[:, 0, 0].astype(float)
            return mu, res, feed, ok
        return self._cache("_modal_value", make)

    def _compensator(self, rows, dz, dc, shared: bool) -> np.ndarray:
        """D at delta = dz (R, W) for loops ``rows`` (``dc``: the one grid when ``shared``)."""
        Md = self._mdelta
        mu, res, feed, ok = self._modal
        if not self.batched:
            if shared or not ok[0]:  # one grid: one solve per grid point, shared by every loop
                flat = (dc if shared else dz).ravel()[None]
                D = _tf_rows(Md[None], self.K[None], (self.La @ self.M)[None], feed[:1], flat)[0]
                return np.broadcast_to(D, dz.shape) if shared else D.reshape(dz.shape)
            return feed[0] + np.sum(res[0][:, None, None] / (dz[None] - mu[0][:, None, None]), axis=0)
        out = np.empty(dz.shape, dtype=complex)
        good = ok[rows]
        if good.any():
            r = rows[good]
            out[good] = feed[r, None] + np.sum(res[r][:, :, None] / (dz[good][:, None, :] - mu[r][:, :, None]), axis=1)
        if not good.all():
            r = rows[~good]
            M, K, La = self.M[r], self.K[r], self.La[r]
            out[~good] = _tf_rows(Md[r], K, La @ M, (La @ K)[:, 0, 0], np.ascontiguousarray(dz[~good]))
        return out

    def response(self, w, rows=None) -> np.ndarray:
        """L at frequencies ``w``: a grid (W,) for every loop, or (N, W) per loop; ``rows``
        picks loops (then ``w`` is (len(rows), W))."""
        num, den = self._polys
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        shared = np.ndim(w) == 1  # one grid for every loop: the compensator once
        w = np.asarray(w, dtype=float)
        dc = _delta(w, self.ts)
        dz = np.broadcast_to(dc, (len(rows),) + dc.shape[-1:]) if shared else dc
        Dz = self._compensator(rows, dz, dc, shared)
        delay = self.delay[rows]
        if not shared:
            G = horner(num[rows], dz) / horner(den[rows], dz)
            return self.gain[rows, None] * Dz * G * (1.0 + dz) ** (-delay[:, None])
        # one grid: the powers of delta once and every loop's polynomials as one product
        powers = dc[None, :] ** np.arange(num.shape[1] - 1, -1, -1)[:, None]
        out = num[rows] @ powers
        out /= den[rows] @ powers
        lags, which = np.unique(delay, return_inverse=True)
        zd = (1.0 + dc)[None, :] ** (-lags[:, None])
        if self.batched:  # every loop its own compensator
            out *= Dz
            out *= zd[which.reshape(-1)]
        else:  # one compensator: times z^-d once per distinct delay, then gathered
            out *= (Dz[:1] * zd)[which.reshape(-1)]
        out *= self.gain[rows, None]
        return out

    def closed_loop(self, rows, k, extra=0) -> np.ndarray:
        """The closed-loop matrices (R, S, S) of loops ``rows`` (one delay), their loop gain
        scaled by ``k`` (R,), with ``extra`` samples of delay added, on the state
        [x(k); u(k-d), ..., u(k-1); xa(k-1)] (r = 0)."""
        rows = np.asarray(rows)
        d = int(self.delay[rows[0]]) + int(extra)
        n = self.Phi.shape[1]
        m = self.M.shape[-1]
        R, S = len(rows), n + d + m
        if self.batched:
            M, K, La = self.M[rows], self.K[rows], self.La[rows]
        else:
            M, K, La = (np.broadcast_to(a, (R,) + a.shape) for a in (self.M, self.K, self.La))
        C = self.C
        lak = (La @ K)[:, 0, 0]
        u_x = -lak[:, None] * C[None, :]  # u(k) = u_x x(k) + u_w w(k)
        u_w = -(La @ M)[:, 0, :]
        g = (np.asarray(k, dtype=float) * self.gain[rows])[:, None] * self.Gamma[rows]
        A = np.zeros((R, S, S))
        A[:, :n, :n] = self.Phi[rows]
        if d == 0:
            A[:, :n, :n] += g[:, :, None] * u_x[:, None, :]
            A[:, :n, n:] += g[:, :, None] * u_w[:, None, :]
        else:
            A[:, :n, n] = g
            idx = np.arange(d - 1)
            A[:, n + idx, n + idx + 1] = 1.0
            A[:, n + d - 1, :n] = u_x
            A[:, n + d - 1, n + d:] = u_w
        A[:, n + d:, :n] = K[:, :, 0:1] * C[None, None, :]
        A[:, n + d:, n + d:] = M
        return A

    def spectral_radius(self, k, rows=None, extra=None) -> np.ndarray:
        """max |eig| of each loop's closed loop with its loop gain scaled by ``k`` and
        ``extra`` (R,) samples of delay added (default none)."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        k = np.broadcast_to(np.asarray(k, dtype=float), rows.shape)
        extra = np.zeros(len(rows), dtype=int) if extra is None else np.broadcast_to(np.asarray(extra, int), rows.shape)
        out = np.empty(len(rows))
        total = self.delay[rows] + extra
        for d in np.unique(total):
            sel = np.nonzero(total == d)[0]
            for a in range(0, len(sel), 256):  # bounded memory
                part = sel[a:a + 256]
                # the matrix depends on the total delay only: one call for rows of any base delay
                mats = self.closed_loop(rows[part], k[part], extra=int(d - self.delay[rows[part[0]]]))
                with np.errstate(all="ignore"):
                    finite = np.all(np.isfinite(mats), axis=(1, 2))
                    r = np.full(len(part), np.inf)
                    if finite.any():
                        r[finite] = np.max(np.abs(np.linalg.eigvals(mats[finite])), axis=-1)
                out[part] = r
        return out


@dataclass(frozen=True)
class Loop:
    """The AOB loop broken at the plant input: compensator (M, K, [L 1]) and a plant
    (Phi, Gamma, C) at sample time ``ts``, with ``gain`` on the plant input and ``delay``
    samples between the command and the plant. ``Phi_minus_I`` and ``M_minus_I``: the
    accurate delta forms, when known."""

    M: np.ndarray
    K: np.ndarray
    La: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    ts: float
    gain: float = 1.0
    delay: int = 0
    Phi_minus_I: np.ndarray | None = None
    M_minus_I: np.ndarray | None = None

    def response(self, w) -> np.ndarray:
        """L(e^{j w Ts}) at the angular frequencies ``w`` [rad/s]."""
        return Loops.of(self).response(np.atleast_1d(np.asarray(w, dtype=float)))[0]

    def closed_loop_matrix(self, k: float = 1.0) -> np.ndarray:
        """The closed loop (r = 0) with the loop gain scaled by ``k``, on the state
        [x(k); u(k-d), ..., u(k-1); xa(k-1)]."""
        return Loops.of(self).closed_loop(np.array([0]), np.array([float(k)]))[0]

    def spectral_radius(self, k: float = 1.0, extra: int = 0) -> float:
        return float(Loops.of(self).spectral_radius(np.array([float(k)]), extra=np.array([int(extra)]))[0])

    def stable(self, k: float = 1.0) -> bool:
        return self.spectral_radius(k) < 1.0


def _bisect_batch(f, lo: np.ndarray, hi: np.ndarray, iters: int = 52) -> np.ndarray:
    """Roots of f (vectorized, a sign change on each [lo, hi]), bisection in log w."""
    a, b = np.log(lo), np.log(hi)
    flo = f(lo)
    for _ in range(iters):
        mid = 0.5 * (a + b)
        fm = f(np.exp(mid))
        same = (fm > 0) == (flo > 0)
        a = np.where(same, mid, a)
        flo = np.where(same, fm, flo)
        b = np.where(same, b, mid)
    return np.exp(0.5 * (a + b))


def _golden_min(f, lo: np.ndarray, hi: np.ndarray, iters: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Minima of f (vectorized) on each [lo, hi], golden-section search in log w: (w, f(w))."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = np.log(lo), np.log(hi)
    c, e = b - g * (b - a), a + g * (b - a)
    fc, fe = f(np.exp(c)), f(np.exp(e))
    for _ in range(iters):
        left = fc < fe
        b = np.where(left, e, b)
        a = np.where(left, a, c)
        c_new = np.where(left, b - g * (b - a), e)
        e_new = np.where(left, c, a + g * (b - a))
        fe_new = np.where(left, fc, np.nan)
        fc_new = np.where(left, np.nan, fe)
        c, e = c_new, e_new
        need_c, need_e = np.isnan(fc_new), np.isnan(fe_new)
        vals_c = f(np.exp(c)) if need_c.any() else fc_new
        vals_e = f(np.exp(e)) if need_e.any() else fe_new
        fc = np.where(need_c, vals_c, fc_new)
        fe = np.where(need_e, vals_e, fe_new)
    x = np.where(fc < fe, c, e)
    return np.exp(x), np.minimum(fc, fe)


def _wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def _crossings(values: np.ndarray):
    """(row, column j) of every sign change between columns j and j + 1 (strictly: a zero or a
    NaN on either side is none), on boolean arrays (an eighth of the memory traffic of signs)."""
    neg, pos = values < 0, values > 0
    return np.nonzero((neg[:, :-1] & pos[:, 1:]) | (pos[:, :-1] & neg[:, 1:]))


def margins_batch(loops: Loops, points: int = 8000, sigma: float = 0.0, whole_delays: bool = True) -> list[Margins]:
    """Every margin of every loop of ``loops`` (see the module docstring). A loop whose response
    overflows (a robot gain of 1e308) is judged by its eigenvalues like any other, without
    numpy's warnings. ``whole_delays=False`` skips the integer delay margin's eigenvalue scan
    (``delay_margin_int`` NaN: for a caller that does not report it)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _margins_batch(loops, points, sigma, whole_delays)


def _margins_batch(loops: Loops, points: int, sigma: float, whole_delays: bool = True) -> list[Margins]:
    ts = loops.ts
    N = len(loops)
    w_nyq = math.pi / ts
    w = np.logspace(-4, math.log10(w_nyq), points)
    w[-1] = w_nyq
    Lw = loops.response(w)  # (N, W)

    def at(rows, x):
        return loops.response(x[:, None], rows=rows)[:, 0]

    radius = loops.spectral_radius(np.ones(N))
    stable = radius < 1.0
    # gain crossovers |L| = 1 and phase crossovers Im L = 0 (with Re L < 0, inside the grid; the
    # Nyquist point, L real, apart), refined in one bisection: one response a step for both
    gi, gj = _crossings(np.abs(Lw) - 1.0)
    pi_, pj = _crossings(Lw.imag[:, :-1])
    rows_x, cols_x = np.concatenate([gi, pi_]), np.concatenate([gj, pj])
    is_gain = np.arange(len(rows_x)) < len(gi)

    def crossing(x):
        L = at(rows_x, x)
        return np.where(is_gain, np.abs(L) - 1.0, L.imag)

    xw = _bisect_batch(crossing, w[cols_x], w[cols_x + 1]) if len(rows_x) else np.array([])
    Lx = at(rows_x, xw) if len(rows_x) else np.array([], dtype=complex)
    gw, pw = xw[is_gain], xw[~is_gain]
    g_phase = np.degrees(np.angle(Lx[is_gain]))
    pL = Lx[~is_gain]
    neg = pL.real < 0
    pi_, pw, pL = pi_[neg], pw[neg], pL[neg]
    L_nyq = Lw[:, -1].real
    nyq = np.nonzero(L_nyq < 0)[0]
    pi_ = np.concatenate([pi_, nyq])
    pw = np.concatenate([pw, np.full(len(nyq), w_nyq)])
    pL = np.concatenate([pL, Lw[nyq, -1]])
    ggroups, pgroups = _by_loop(gi, N), _by_loop(pi_, N)  # each loop's crossovers, in their order
    critical = [sorted({(float(1.0 / abs(v)), float(x)) for v, x in zip(pL[sel], pw[sel])}) for sel in pgroups]
    intervals, edges = _gain_intervals(loops, critical, stable)
    continuous = [_continuous_delay(ggroups[i], gw, g_phase, Lw[i, -1], ts) for i in range(N)]
    ints = _delay_margins_int(loops, stable, continuous) if whole_delays else [(math.nan, False)] * N
    e_abs = np.abs(1.0 + Lw)
    mods, disks = _modulus(loops, Lw, w, stable, cs=(0.0, (sigma - 1.0) / 2.0), e_abs=e_abs)
    extra = _figures(Response(loops, w, Lw, stable))
    out = []
    for i in range(N):
        gsel = ggroups[i]
        gc, gph = gw[gsel], g_phase[gsel]
        psel = pgroups[i]
        pc = np.sort(pw[psel])
        delay_s, w_delay = continuous[i]
        d_int, bounded = ints[i]
        if not stable[i]:
            out.append(Margins(stable=False, spectral_radius=float(radius[i]), gain_margin_db=math.nan,
                               phase_margin_deg=math.nan, gain_crossover_rad_s=None, phase_crossover_rad_s=None,
                               gain_margin_low_db=None, gain_margin_low_rad_s=None, gain_interval=(0.0, 0.0),
                               gain_intervals=tuple(intervals[i]), delay_margin_s=math.nan,
                               delay_margin_samples=math.nan, delay_margin_rad_s=None, delay_margin_int=math.nan,
                               delay_margin_int_bounded=False, modulus_margin=math.nan, modulus_margin_rad_s=None,
                               gain_crossovers_rad_s=tuple(float(x) for x in np.sort(gc)),
                               phase_crossovers_rad_s=tuple(float(x) for x in pc)))
            continue
        if len(gc):
            dist = np.abs(_wrap(180.0 + gph))
            t = int(np.argmin(dist))
            pm, wgc = float(dist[t]), float(gc[t])
        else:
            pm, wgc = math.inf, None
        if d_int + 1 < delay_s / ts and not bounded:  # the eigenvalues are the judge: d_int + 1 extra samples fail
            delay_s, w_delay = (d_int + 1) * ts, None
        (k_low, w_low), (k_high, w_high) = edges[i]
        out.append(Margins(stable=True, spectral_radius=float(radius[i]),
                           gain_margin_db=(20.0 * math.log10(k_high) if math.isfinite(k_high) else math.inf),
                           phase_margin_deg=pm, gain_crossover_rad_s=wgc, phase_crossover_rad_s=w_high,
                           gain_margin_low_db=(-20.0 * math.log10(k_low) if k_low > 0 else None),
                           gain_margin_low_rad_s=w_low if k_low > 0 else None, gain_interval=(k_low, k_high),
                           gain_intervals=tuple(intervals[i]), delay_margin_s=float(delay_s),
                           delay_margin_samples=float(delay_s / ts), delay_margin_rad_s=w_delay,
                           delay_margin_int=d_int, delay_margin_int_bounded=bounded,
                           modulus_margin=mods[i][0], modulus_margin_rad_s=mods[i][1],
                           disk=DiskMargin.of(disks[i][0], sigma, disks[i][1]),
                           extra=MappingProxyType({k: float(v[i]) for k, v in extra.items()}),
                           gain_crossovers_rad_s=tuple(float(x) for x in np.sort(gc)),
                           phase_crossovers_rad_s=tuple(float(x) for x in pc)))
    return out


def _figures(resp: Response) -> dict[str, np.ndarray]:
    """Every registered figure of every loop (NaN for an unstable loop)."""
    out = {}
    for name, fig in _FIGURES.items():
        v = np.asarray(fig.compute(resp), dtype=float).reshape(-1)
        if v.shape != (len(resp.loops),):
            raise ValueError(f"margin {name}: compute returned {v.shape[0]} values for {len(resp.loops)} loops")
        out[name] = np.where(resp.stable, v, np.nan)
    return out


def _by_loop(loop_of: np.ndarray, N: int) -> list[np.ndarray]:
    """The positions of each loop 0..N-1 in ``loop_of`` (the loop of each crossover), in their
    order: what ``loop_of == i`` selects, for every i in one sort (not N passes over them)."""
    order = np.argsort(loop_of, kind="stable")
    bounds = np.searchsorted(loop_of[order], np.arange(N + 1))
    return [order[bounds[i]:bounds[i + 1]] for i in range(N)]


def _continuous_delay(sel, gw, g_phase, L_nyq: complex, ts: float) -> tuple[float, float | None]:
    """(delay margin [s], the frequency setting it) of a loop whose gain crossovers are at the
    positions ``sel``: the lag that brings a gain crossover to -180 degrees, the Nyquist frequency
    included (|L(-1)| > 1 with L(-1) > 0: one sample, Ts, flips it onto the negative real axis
    beyond -1)."""
    gc, gph = gw[sel], g_phase[sel]
    cands = [(float(np.radians((p + 180.0) % 360.0) / x), float(x)) for p, x in zip(gph, gc)]
    if L_nyq.real > 1.0:
        cands.append((ts, math.pi / ts))
    if not cands:
        return math.inf, None
    return min(cands)


def _delay_margins_int(loops: Loops, stable: np.ndarray, continuous: list) -> list[tuple[float, bool]]:
    """Per loop (the most extra whole samples e such that the loop with 1..e extra samples is
    stable, whether that is only a lower bound): eigenvalues of the loop with each extra sample
    in turn, up to DELAY_SCAN_LIMIT; inf where |L| < 1 at every frequency (no delay destabilizes
    it: small gain), NaN for an unstable loop."""
    N = len(loops)
    out: list = [(math.nan, False)] * N
    pending = []
    for i in range(N):
        if not stable[i]:
            continue
        if not math.isfinite(continuous[i][0]):
            out[i] = (math.inf, False)
        else:
            pending.append(i)
    e = 1
    while pending and e <= DELAY_SCAN_LIMIT:
        rows = np.array(pending)
        r = loops.spectral_radius(np.ones(len(rows)), rows=rows, extra=np.full(len(rows), e))
        still = []
        for i, ri in zip(pending, r):
            if ri >= 1.0:
                out[i] = (float(e - 1), False)
            else:
                still.append(i)
        pending = still
        e += 1
    for i in pending:
        out[i] = (float(DELAY_SCAN_LIMIT), True)
    return out


def _distance(L: np.ndarray, c: float) -> np.ndarray:
    """|1 + L| / |1 + c (1 + L)| = 1 / |S + c| with S = 1 / (1 + L): c = 0 gives the modulus
    margin's |1 + L|, c = (sigma - 1)/2 the disk margin's (Seiler, Packard and Gahinet, 2020)."""
    e = 1.0 + L
    return np.abs(e) / np.abs(1.0 + c * e)


def _modulus(loops: Loops, Lw: np.ndarray, w: np.ndarray, stable: np.ndarray, cs=(0.0,), keep: int = 3,
             e_abs: np.ndarray | None = None) -> list[list]:
    """For each c of ``cs``: (min over frequency of :func:`_distance` (c), its frequency) per
    stable loop: the grid's lowest local minima (up to ``keep``, the grid's ends included)
    refined by golden-section search between their neighbours, every c's refinements in one
    search (``e_abs``: |1 + L| on the grid, when already at hand)."""
    N, W = Lw.shape
    rows_s = np.nonzero(stable)[0]
    if not len(rows_s):
        return [[(math.nan, None)] * N for _ in cs]
    e = 1.0 + Lw[rows_s]
    base = np.abs(e) if e_abs is None else e_abs[rows_s]
    k = min(keep, W)
    grids, picks = [], []
    for c in cs:
        dist = base / np.abs(1.0 + c * e) if c else base
        mask = np.zeros(dist.shape, dtype=bool)
        mask[:, 1:-1] = (dist[:, 1:-1] <= dist[:, :-2]) & (dist[:, 1:-1] <= dist[:, 2:])
        mask[:, 0] = dist[:, 0] <= dist[:, 1]
        mask[:, -1] = dist[:, -1] <= dist[:, -2]
        vals = np.where(mask, dist, np.inf)
        pick = np.argpartition(vals, k - 1, axis=1)[:, :k]  # each row's k lowest local minima
        sel_r, sel_k = np.nonzero(np.isfinite(np.take_along_axis(vals, pick, axis=1)))
        grids.append(dist)
        picks.append((sel_r, pick[sel_r, sel_k]))
    sel_all = np.concatenate([r for r, _ in picks])
    j_all = np.concatenate([j for _, j in picks])
    c_all = np.concatenate([np.full(len(r), float(c)) for c, (r, _) in zip(cs, picks)])
    rows_a = rows_s[sel_all]
    xw, fv = _golden_min(lambda x: _distance(loops.response(x[:, None], rows=rows_a)[:, 0], c_all),
                         w[np.maximum(j_all - 1, 0)], w[np.minimum(j_all + 1, W - 1)], iters=64)
    outs, at = [], 0
    for dist, (sel_r, _) in zip(grids, picks):
        jb = np.argmin(dist, axis=1)  # the grid's own best stays a candidate (the refinement only lowers it)
        best_v, best_w = dist[np.arange(len(rows_s)), jb].astype(float), w[jb].astype(float)
        for t, r in enumerate(sel_r, at):  # the lowest refined value of each row, if below the grid's best
            if fv[t] < best_v[r]:
                best_v[r], best_w[r] = fv[t], xw[t]
        at += len(sel_r)
        out: list = [(math.nan, None)] * N
        for r, i in enumerate(rows_s):
            out[i] = (float(best_v[r]), float(best_w[r]))
        outs.append(out)
    return outs


def _gain_intervals(loops: Loops, critical: list, stable: np.ndarray):
    """Per loop: every interval of stable loop gains (from the critical gains, each interval
    classified by the eigenvalues at a gain inside it), and the edges ((k_low, w), (k_high, w))
    of the one containing 1, each checked by the eigenvalues just inside and just outside
    (else found by an eigenvalue scan from 1)."""
    N = len(loops)
    tests_rows, tests_k, spans = [], [], []
    for i in range(N):
        ks = [c[0] for c in critical[i]]
        bounds = [0.0] + ks + [math.inf]
        sp = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            t = 0.5 * b if a == 0.0 else (2.0 * a if not math.isfinite(b) else math.sqrt(a * b))
            sp.append((a, b, len(tests_k)))
            tests_rows.append(i)
            tests_k.append(t)
        spans.append(sp)
    r = loops.spectral_radius(np.array(tests_k), rows=np.array(tests_rows, dtype=int)) if tests_k else np.array([])
    freq = [dict(critical[i]) for i in range(N)]
    intervals, edges, check_rows, check_k = [], [], [], []
    for i in range(N):
        merged = []
        for a, b, t in spans[i]:
            if r[t] < 1.0:
                if merged and merged[-1][1] == a:
                    merged[-1] = (merged[-1][0], b)
                else:
                    merged.append((a, b))
        intervals.append(merged)
        edge = None
        if stable[i]:
            hit = [iv for iv in merged if iv[0] < 1.0 < iv[1]]
            if hit:
                edge = hit[0]
                for k in (edge[0] * (1 + EDGE_CHECK), edge[0] * (1 - EDGE_CHECK), edge[1] * (1 - EDGE_CHECK),
                          edge[1] * (1 + EDGE_CHECK)):
                    check_rows.append(i)
                    check_k.append(k if math.isfinite(k) and k > 0 else 1.0)
        edges.append(edge)
    rc = loops.spectral_radius(np.array(check_k), rows=np.array(check_rows, dtype=int)) if check_k else np.array([])
    out, scan = [], []
    pos = 0
    for i in range(N):
        if not stable[i]:
            out.append(((0.0, None), (0.0, None)))
            continue
        edge = edges[i]
        ok = False
        if edge is not None:
            c = rc[pos:pos + 4]
            pos += 4
            lo, hi = edge
            ok = ((lo == 0.0 or (c[0] < 1.0 and c[1] >= 1.0)) and
                  (not math.isfinite(hi) or (c[2] < 1.0 and c[3] >= 1.0)))
        if not ok:  # the frequency analysis missed a crossing: the eigenvalues decide alone (below)
            scan.append(i)
            out.append(None)
            continue
        lo, hi = edge
        out.append(((lo, freq[i].get(lo)), (hi, freq[i].get(hi) if math.isfinite(hi) else None)))
    if scan:
        for i, (lo, hi) in zip(scan, _scan_edges(loops, scan)):
            if (lo, hi) not in intervals[i]:
                intervals[i] = sorted(intervals[i] + [(lo, hi)])
            out[i] = ((lo, None), (hi, None))
    return intervals, out


def _scan_edges(loops: Loops, rows) -> list[tuple[float, float]]:
    """Per loop of ``rows``: the stable interval of loop gains around 1 by eigenvalues alone,
    steps of SCAN_RATIO over SCAN_DECADES either side, then bisection of the first unstable step
    (0 / inf when none). Every loop's scan and bisection run together (one batch of eigenvalues
    a step), each loop's numbers as if scanned alone."""
    rows = np.asarray(rows, dtype=int)
    steps = int(math.ceil(SCAN_DECADES * math.log(10.0) / math.log(SCAN_RATIO)))
    res = {}
    for sign in (1.0, -1.0):
        ks = SCAN_RATIO ** (sign * np.arange(1, steps + 1))
        r = loops.spectral_radius(np.tile(ks, len(rows)), rows=np.repeat(rows, len(ks))).reshape(len(rows), len(ks))
        bad = r >= 1.0
        hit = bad.any(axis=1)
        j = np.argmax(bad, axis=1)
        good_k = np.where(j == 0, 1.0, ks[np.maximum(j - 1, 0)])
        bad_k = ks[j]
        live = np.nonzero(hit)[0]
        for _ in range(50):
            if not len(live):
                break
            mid = np.sqrt(good_k[live] * bad_k[live])
            ok = loops.spectral_radius(mid, rows=rows[live]) < 1.0
            good_k[live] = np.where(ok, mid, good_k[live])
            bad_k[live] = np.where(ok, bad_k[live], mid)
        res[sign] = np.where(hit, good_k, math.inf if sign > 0 else 0.0)
    return [(float(lo), float(hi)) for lo, hi in zip(res[-1.0], res[1.0])]


def loop_margins(loop: Loop, points: int = 8000, sigma: float = 0.0) -> Margins:
    """Every margin of one loop (see the module docstring), crossovers refined by bisection; the
    disk margin of skew ``sigma``."""
    return margins_batch(Loops.of(loop), points, sigma)[0]
