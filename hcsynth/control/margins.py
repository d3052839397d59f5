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
  1/|L| at the phase crossovers (and the Nyquist frequency); from 1 outwards, an edge is the
  first whose just-inside gain is stable and just-outside gain unstable by the eigenvalues
  (else an eigenvalue scan finds it). ``gain_margin_db`` = 20 log10 k_high,
  ``gain_margin_low_db`` = -20 log10 k_low; ``gain_intervals`` lists every stable interval (a
  loop may be stable on several), each interval between two critical gains classified by the
  eigenvalues at a gain inside it;
- the phase margin: the smallest phase change, of either sign, that puts a gain crossover
  on -1 (min over the crossovers of |180 + angle L| wrapped to [0, 180]): never negative for a
  stable loop;
- the delay margin: the smallest extra delay that brings a gain crossover to -180 degrees,
  min over crossovers of ((angle L + 180) mod 360) / w, with the Nyquist frequency included
  (where |L(-1)| > 1 and L(-1) > 0 one sample flips its sign: a lag of Ts); and the integer
  delay margin ``delay_margin_int``: the most extra whole samples for which the closed loop
  and every shorter one are stable (eigenvalues), at most :data:`DELAY_SCAN_LIMIT`;
- the modulus margin: min |1 + L| up to Nyquist, refined around the grid's minima and around
  the closed-loop poles near the unit circle.

Crossovers are sign changes on a log-spaced grid (with points across the shared compensator's
narrow resonances: :func:`_grid`) refined by a root search; :func:`margin_arrays` gives every
figure of many loops as arrays, :func:`margins_batch` one :class:`Margins` per loop.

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

EIG_CHUNK_ENTRIES = 2**19  # the closed-loop matrices built at once: at most this many entries (4 MiB)
BLOCK_POINTS = 32768  # the grid's response is read in blocks of this many points (loops x frequencies): in cache
MINIMA_KEPT = 3  # the grid's lowest local minima of |1 + L| (and the disk's distance) refined per loop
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


def _lag(w, ts: float, d) -> np.ndarray:
    """z^-d = exp(-j d w Ts): d samples of delay at the frequencies w."""
    x = np.asarray(d, dtype=float) * np.asarray(w, dtype=float) * ts
    return np.cos(x) - 1j * np.sin(x)


@dataclass(frozen=True)
class GridParts:
    """What every loop's response on one frequency grid shares (:meth:`Loops.on_grid`): the grid
    ``w`` [rad/s], delta = z - 1 on it, its powers (highest first), each loop's row of the distinct
    delays' lags ``zd`` (``which``), and for a shared compensator D z^-d per delay (over the plants'
    shared denominator where they have one) as ``factor``."""

    w: np.ndarray
    dc: np.ndarray
    powers: np.ndarray
    which: np.ndarray
    zd: np.ndarray
    factor: np.ndarray | None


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
    #: the eigenvalues (R, S) of finite real matrices (R, S, S): numpy's, or the drawn loops'
    #: compiled solver (hcsynth.analysis.eigen, which leaves every verdict near |z| = 1 to numpy)
    eigvals: Callable[[np.ndarray], np.ndarray] = np.linalg.eigvals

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
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        if np.ndim(w) == 1:  # one grid for every loop: what the loops share once
            return self.grid_response(self.on_grid(w), rows)
        num, den = self._polys
        w = np.asarray(w, dtype=float)
        dz = _delta(w, self.ts)
        Dz = self._compensator(rows, dz, dz, False)
        G = horner(num[rows], dz) / horner(den[rows], dz)
        return self.gain[rows, None] * Dz * G * _lag(w, self.ts, self.delay[rows][:, None])

    def on_grid(self, w) -> "GridParts":
        """What the responses of these loops on one grid ``w`` (W,) share (:meth:`grid_response`)."""
        num, den = self._polys
        w = np.asarray(w, dtype=float)
        dc = _delta(w, self.ts)
        powers = dc[None, :] ** np.arange(num.shape[1] - 1, -1, -1)[:, None]  # the powers of delta once
        lags, which = np.unique(self.delay, return_inverse=True)
        zd = _lag(w[None, :], self.ts, lags[:, None])
        factor = None
        if not self.batched:  # one compensator: D z^-d once per delay (and / den, when the plants share it)
            Dc = self._compensator(np.arange(1), dc[None], dc, True)[:1]
            factor = Dc * zd / (den[:1] @ powers) if self._den_shared else Dc * zd
        return GridParts(w=w, dc=dc, powers=powers, which=which.reshape(-1), zd=zd, factor=factor)

    def grid_response(self, g: "GridParts", rows) -> np.ndarray:
        """L (len(rows), W) of loops ``rows`` on the grid of ``g``: every loop's polynomials
        (times its gain) as one product with the shared powers."""
        num, den = self._polys
        rows = np.asarray(rows)
        out = (num[rows] * self.gain[rows, None]) @ g.powers
        if self.batched:  # every loop its own compensator
            out /= den[rows] @ g.powers
            out *= self._compensator(rows, np.broadcast_to(g.dc, (len(rows),) + g.dc.shape), g.dc, True)
            out *= g.zd[g.which[rows]]
        elif self._den_shared:  # one compensator and one plant denominator
            out *= g.factor[0] if len(g.factor) == 1 else g.factor[g.which[rows]]
        else:  # one compensator: times z^-d once per distinct delay, then gathered
            out /= den[rows] @ g.powers
            out *= g.factor[g.which[rows]]
        return out

    @property
    def _den_shared(self) -> bool:
        """Whether every loop's plant has the same denominator (one axis and one tissue lag)."""
        return self._cache("_den_shared_value", lambda: bool(np.all(self._polys[1] == self._polys[1][:1])))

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

    def eigenvalues(self, k, rows=None, extra=None) -> np.ndarray:
        """The eigenvalues (R, S) of each loop's closed loop with its loop gain scaled by ``k`` and
        ``extra`` (R,) samples of delay added (default none), NaN after a loop's own S of them (a
        smaller delay); every one inf for a loop whose matrix is not finite."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        k = np.broadcast_to(np.asarray(k, dtype=float), rows.shape)
        extra = np.zeros(len(rows), dtype=int) if extra is None else np.broadcast_to(np.asarray(extra, int), rows.shape)
        total = self.delay[rows] + extra
        n, m = self.Phi.shape[1], self.M.shape[-1]
        out = np.full((len(rows), n + m + (int(total.max()) if len(rows) else 0)), np.nan, dtype=complex)
        for d in np.unique(total):
            sel = np.nonzero(total == d)[0]
            size = n + m + int(d)
            chunk = max(16, EIG_CHUNK_ENTRIES // (size * size))  # bounded memory
            for a in range(0, len(sel), chunk):
                part = sel[a:a + chunk]
                # the matrix depends on the total delay only: one call for rows of any base delay
                mats = self.closed_loop(rows[part], k[part], extra=int(d - self.delay[rows[part[0]]]))
                with np.errstate(all="ignore"):
                    finite = np.all(np.isfinite(mats), axis=(1, 2))
                    ev = np.full((len(part), mats.shape[1]), np.inf, dtype=complex)
                    if finite.any():
                        ev[finite] = self.eigvals(mats[finite])
                out[part, :mats.shape[1]] = ev
        return out

    def spectral_radius(self, k, rows=None, extra=None) -> np.ndarray:
        """max |eig| of each loop's closed loop with its loop gain scaled by ``k`` and
        ``extra`` (R,) samples of delay added (default none)."""
        ev = self.eigenvalues(k, rows, extra)
        if not ev.shape[0]:
            return np.empty(0)
        return np.nanmax(np.abs(ev), axis=1)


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


ROOT_ITERS = 100  # the crossings' root finder: its bound on iterations (it converges in about 10)
PHASE_ROOT = 1e-6  # a phase crossover's |Im L| / |L| at its refined root (a pole's sign change is of order 1)
ROOT_WIDTH = 1e-12  # ... done when its bracket is this fraction of its first (a grid cell), or a few ulps
MIN_WIDTH = 1e-6  # the minima's search runs until its bracket is this fraction of its first width


def _bracket_tolerance(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """A search's tolerance on each bracket [a, b] (log w): ``fraction`` of its width, and never
    under a few ulps of its ends."""
    return fraction * (b - a) + 4.0 * np.finfo(float).eps * np.maximum(np.abs(a), np.abs(b))


def _illinois(f, lo: np.ndarray, hi: np.ndarray, iters: int = ROOT_ITERS) -> np.ndarray:
    """Roots of f (vectorized: ``f(sel, x)`` at the points x of the rows ``sel``; a sign change
    on each [lo, hi]) in log w, by the Illinois variant of regula falsi: the bracket is kept and
    both of its ends converge (superlinearly); a row is done when its bracket is ROOT_WIDTH of
    its first width (a crossing's frequency to about 1e-13 relative) or a few ulps, or f is 0. A
    step is kept half a tolerance inside its bracket (a non-finite one bisects), so an end that
    has converged closes the bracket at the next step."""
    a, b = np.log(lo), np.log(hi)
    fa = f(np.arange(len(a)), lo)
    fb = f(np.arange(len(a)), hi)
    tol = _bracket_tolerance(a, b, ROOT_WIDTH)
    side = np.zeros(len(a), dtype=np.int8)  # which end the last two steps kept (Illinois halves its f)
    root = 0.5 * (a + b)
    live = np.nonzero(np.isfinite(fa) & np.isfinite(fb))[0]
    for _ in range(iters):
        if not len(live):
            break
        A, B, FA, FB = a[live], b[live], fa[live], fb[live]
        c = (A * FB - B * FA) / (FB - FA)
        half = 0.5 * tol[live]  # never on an end: a step within tol of a converged end closes the bracket
        c = np.where(np.isfinite(c), np.clip(c, A + half, B - half), 0.5 * (A + B))
        fc = f(live, np.exp(c))
        same_b = (fc > 0) == (FB > 0)  # the root lies in [A, c]: c replaces B
        keep_a = same_b & (side[live] == -1)
        keep_b = ~same_b & (side[live] == 1)
        a[live] = np.where(same_b, A, c)
        b[live] = np.where(same_b, c, B)
        fa[live] = np.where(same_b, np.where(keep_a, 0.5 * FA, FA), fc)
        fb[live] = np.where(same_b, fc, np.where(keep_b, 0.5 * FB, FB))
        side[live] = np.where(same_b, -1, 1)
        root[live] = c
        width = b[live] - a[live]
        done = (fc == 0) | ~np.isfinite(fc) | (width <= tol[live])
        live = live[~done]
    return np.exp(root)


def _brent_min(f, lo: np.ndarray, hi: np.ndarray, width: float = MIN_WIDTH,
               iters: int = ROOT_ITERS) -> tuple[np.ndarray, np.ndarray]:
    """Minima of f (vectorized: ``f(sel, x)`` at the points x of the rows ``sel``) on each
    [lo, hi] in log w, by Brent's method (parabolic steps through the three best points, a
    golden-section step where a parabola would not shrink the bracket enough): a row is done
    when its bracket is ``width`` of its first width about its best point (a minimum's value is
    then exact to about (width x bracket / the minimum's own width)^2 relative: 1e-10 or better for
    the brackets here, at most eight times the minimum's width): (w, f(w)) of each row's best
    evaluated point."""
    g = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = np.log(lo), np.log(hi)
    n = len(a)
    x = a + g * (b - a)
    fx = f(np.arange(n), np.exp(x)) if n else np.zeros(0)
    w_, v = x.copy(), x.copy()
    fw, fv = fx.copy(), fx.copy()
    d, e = np.zeros(n), np.zeros(n)
    tol = _bracket_tolerance(a, b, 0.25 * width)
    live = np.arange(n)
    for _ in range(iters):
        A, B, X, W, V = a[live], b[live], x[live], w_[live], v[live]
        FX, FW, FV, D, E, tol1 = fx[live], fw[live], fv[live], d[live], e[live], tol[live]
        tol2 = 2.0 * tol1
        xm = 0.5 * (A + B)
        done = np.abs(X - xm) <= tol2 - 0.5 * (B - A)
        live, A, B, X, W, V, FX, FW, FV, D, E, xm, tol1, tol2 = (z[~done] for z in (live, A, B, X, W, V, FX, FW, FV,
                                                                                    D, E, xm, tol1, tol2))
        if not len(live):
            break
        # the parabola through (x, fx), (w, fw), (v, fv): its step p / q from x
        r = (X - W) * (FX - FV)
        q = (X - V) * (FX - FW)
        p = (X - V) * q - (X - W) * r
        q = 2.0 * (q - r)
        p = np.where(q > 0, -p, p)
        q = np.abs(q)
        with np.errstate(divide="ignore", invalid="ignore"):
            para = ((np.abs(E) > tol1) & (np.abs(p) < np.abs(0.5 * q * E)) & (p > q * (A - X)) & (p < q * (B - X)))
            step = np.where(para, p / np.where(q == 0, 1.0, q), 0.0)
        near_end = para & (((X + step) - A < tol2) | (B - (X + step) < tol2))
        step = np.where(near_end, np.copysign(tol1, xm - X), step)
        gold_e = np.where(X >= xm, A - X, B - X)
        E_new = np.where(para, D, gold_e)
        D_new = np.where(para, step, g * gold_e)
        U = np.where(np.abs(D_new) >= tol1, X + D_new, X + np.copysign(tol1, D_new))
        FU = f(live, np.exp(U))
        better = FU <= FX
        # the bracket shrinks to the side of the best point
        A_n = np.where(better, np.where(U >= X, X, A), np.where(U < X, U, A))
        B_n = np.where(better, np.where(U >= X, B, X), np.where(U < X, B, U))
        second = ~better & ((FU <= FW) | (W == X))
        third = ~better & ~second & ((FU <= FV) | (V == X) | (V == W))
        V_n = np.where(better, W, np.where(second, W, np.where(third, U, V)))
        FV_n = np.where(better, FW, np.where(second, FW, np.where(third, FU, FV)))
        W_n = np.where(better, X, np.where(second, U, W))
        FW_n = np.where(better, FX, np.where(second, FU, FW))
        a[live], b[live] = A_n, B_n
        x[live], fx[live] = np.where(better, U, X), np.where(better, FU, FX)
        w_[live], fw[live], v[live], fv[live] = W_n, FW_n, V_n, FV_n
        d[live], e[live] = D_new, E_new
    return np.exp(x), fx


def _wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def _crossings(values: np.ndarray):
    """(row, column j) of every sign change between columns j and j + 1 (strictly: a zero or a
    NaN on either side is none), on boolean arrays (an eighth of the memory traffic of signs)."""
    neg, pos = values < 0, values > 0
    return np.nonzero((neg[:, :-1] & pos[:, 1:]) | (pos[:, :-1] & neg[:, 1:]))


def _first_by_row(rows: np.ndarray, N: int, *keys) -> np.ndarray:
    """Per loop 0..N-1: the position in the flat arrays (``rows``: the loop of each entry) of its
    entry with the smallest ``keys`` (compared in their order), -1 where it has none."""
    out = np.full(N, -1)
    if not len(rows):
        return out
    order = np.lexsort(tuple(reversed(keys)) + (rows,))
    ro = rows[order]
    first = np.searchsorted(ro, np.arange(N))
    at = np.minimum(first, len(ro) - 1)
    has = (first < len(ro)) & (ro[at] == np.arange(N))
    out[has] = order[at[has]]
    return out


@dataclass(frozen=True)
class MarginArrays:
    """Every margin of N loops as arrays (the fields of :class:`Margins`; NaN where a figure is
    undefined or a frequency is None; ``k_low``/``k_high`` the gain interval's edges). With
    ``detail`` (:func:`margin_arrays`) also each loop's crossovers and stable gain intervals."""

    stable: np.ndarray
    spectral_radius: np.ndarray
    k_low: np.ndarray
    k_high: np.ndarray
    gain_margin_low_rad_s: np.ndarray
    phase_crossover_rad_s: np.ndarray
    phase_margin_deg: np.ndarray
    gain_crossover_rad_s: np.ndarray
    delay_margin_s: np.ndarray
    delay_margin_rad_s: np.ndarray
    delay_margin_int: np.ndarray
    delay_margin_int_bounded: np.ndarray
    modulus_margin: np.ndarray
    modulus_margin_rad_s: np.ndarray
    disk_alpha: np.ndarray
    disk_rad_s: np.ndarray
    ts: float
    extra: Mapping[str, np.ndarray]
    gain_crossovers: list | None = None  # per loop: its gain crossovers [rad/s], ascending
    phase_crossovers: list | None = None
    gain_intervals: list | None = None

    @property
    def gain_margin_db(self) -> np.ndarray:
        """20 log10 k_high (inf: no upper limit; NaN: unstable)."""
        with np.errstate(divide="ignore"):
            return np.where(self.stable, 20.0 * np.log10(self.k_high), np.nan)

    @property
    def gain_margin_low_db(self) -> np.ndarray:
        """-20 log10 k_low (NaN: no lower limit, or unstable)."""
        with np.errstate(divide="ignore"):
            return np.where(self.stable & (self.k_low > 0), -20.0 * np.log10(np.where(self.k_low > 0, self.k_low, 1.0)),
                            np.nan)

    @property
    def delay_margin_samples(self) -> np.ndarray:
        return self.delay_margin_s / self.ts


def _none(v) -> float | None:
    return None if math.isnan(v) else float(v)


def _as_margins(a: MarginArrays, sigma: float) -> list[Margins]:
    """One :class:`Margins` per loop from ``a`` (computed with ``detail``)."""
    out = []
    gm, gm_low = a.gain_margin_db, a.gain_margin_low_db
    for i in range(len(a.stable)):
        gc = tuple(float(x) for x in a.gain_crossovers[i])
        pc = tuple(float(x) for x in a.phase_crossovers[i])
        intervals = tuple(a.gain_intervals[i])
        if not a.stable[i]:
            out.append(Margins(stable=False, spectral_radius=float(a.spectral_radius[i]), gain_margin_db=math.nan,
                               phase_margin_deg=math.nan, gain_crossover_rad_s=None, phase_crossover_rad_s=None,
                               gain_margin_low_db=None, gain_margin_low_rad_s=None, gain_interval=(0.0, 0.0),
                               gain_intervals=intervals, delay_margin_s=math.nan,
                               delay_margin_samples=math.nan, delay_margin_rad_s=None, delay_margin_int=math.nan,
                               delay_margin_int_bounded=False, modulus_margin=math.nan, modulus_margin_rad_s=None,
                               gain_crossovers_rad_s=gc, phase_crossovers_rad_s=pc))
            continue
        k_low, k_high = float(a.k_low[i]), float(a.k_high[i])
        out.append(Margins(stable=True, spectral_radius=float(a.spectral_radius[i]), gain_margin_db=float(gm[i]),
                           phase_margin_deg=float(a.phase_margin_deg[i]),
                           gain_crossover_rad_s=_none(a.gain_crossover_rad_s[i]),
                           phase_crossover_rad_s=_none(a.phase_crossover_rad_s[i]),
                           gain_margin_low_db=_none(gm_low[i]), gain_margin_low_rad_s=_none(a.gain_margin_low_rad_s[i]),
                           gain_interval=(k_low, k_high), gain_intervals=intervals,
                           delay_margin_s=float(a.delay_margin_s[i]), delay_margin_samples=float(a.delay_margin_s[i] / a.ts),
                           delay_margin_rad_s=_none(a.delay_margin_rad_s[i]), delay_margin_int=float(a.delay_margin_int[i]),
                           delay_margin_int_bounded=bool(a.delay_margin_int_bounded[i]),
                           modulus_margin=float(a.modulus_margin[i]), modulus_margin_rad_s=_none(a.modulus_margin_rad_s[i]),
                           disk=DiskMargin.of(float(a.disk_alpha[i]), sigma, _none(a.disk_rad_s[i])),
                           extra=MappingProxyType({k: float(v[i]) for k, v in a.extra.items()}),
                           gain_crossovers_rad_s=gc, phase_crossovers_rad_s=pc))
    return out


def margins_batch(loops: Loops, points: int = 8000, sigma: float = 0.0, whole_delays: bool = True) -> list[Margins]:
    """Every margin of every loop of ``loops`` (see the module docstring), as :class:`Margins`.
    ``whole_delays=False`` skips the integer delay margin's eigenvalue scan (``delay_margin_int``
    NaN: for a caller that does not report it)."""
    return _as_margins(margin_arrays(loops, points, sigma, whole_delays, detail=True), sigma)


def margin_arrays(loops: Loops, points: int = 8000, sigma: float = 0.0, whole_delays: bool = True,
                  detail: bool = False, modulus: bool = True) -> MarginArrays:
    """Every margin of every loop of ``loops`` as arrays (see the module docstring); ``detail``
    adds each loop's crossovers and every interval of stable loop gains (one eigenvalue problem
    per interval more); ``modulus=False`` leaves the modulus margin out (NaN; the disk margin
    stays: for a caller that does not report it). A loop whose response overflows (a robot gain
    of 1e308) is judged by its eigenvalues like any other, without numpy's warnings."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _margin_arrays(loops, points, sigma, whole_delays, detail, modulus)


FEATURE_CELLS = 3.0  # a pole or zero whose resonance is narrower than this many grid cells gets points of its own
FEATURE_FINEST = 1e-12  # ... at relative offsets halving from a cell down to this (or an eighth of its width)


def _narrow_roots(roots: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which of ``roots`` (complex, any shape) resonate on the unit circle more narrowly than
    FEATURE_CELLS grid cells of ``step`` (log w): the upper-half-plane ones whose width
    |1 - |r|| / angle(r) in log w is under it. (mask, angle, width), each of ``roots``' shape."""
    roots = np.asarray(roots, dtype=complex)
    with np.errstate(all="ignore"):
        theta = np.abs(np.angle(roots))
        width = np.abs(1.0 - np.hypot(roots.real, roots.imag)) / theta  # |r| as libm's hypot gives it (a tone: 1)
    return (roots.imag > 0) & (theta < math.pi) & (width < FEATURE_CELLS * step), theta, width


def _resonances(roots: np.ndarray, ts: float, step: float) -> np.ndarray:
    """Frequencies [rad/s] across the resonance of each of ``roots`` narrower than a few cells
    (:func:`_narrow_roots`): w_r exp(+-e) for e halving from one cell to an eighth of the width (to
    FEATURE_FINEST for a root on the circle, a tone, whose |L| is unbounded there), and w_r
    itself off the circle; so a pair of crossings around it is bracketed at any scale."""
    narrow, theta, width = _narrow_roots(np.ravel(roots), step)
    out = []
    for th, wd in zip(theta[narrow], width[narrow]):
        finest = max(wd / 8.0, FEATURE_FINEST)
        e = step * 0.5 ** np.arange(int(math.ceil(math.log2(step / finest))) + 1)
        out.append(th / ts * np.exp(np.concatenate([-e, e] + ([np.zeros(1)] if wd > 0 else []))))
    return np.concatenate(out) if out else np.zeros(0)


def _step(loops: Loops, points: int) -> float:
    """The log-spaced grid's step in log w."""
    return math.log(math.pi / loops.ts / 1e-4) / (points - 1)


def _grid(loops: Loops, points: int) -> np.ndarray:
    """The frequency grid [rad/s]: ``points`` log-spaced from 1e-4 rad/s to Nyquist, and, for a
    compensator shared by every loop, points across each of its poles' and zeros' resonances
    narrower than a few cells (the plants' poles and zeros are real: no resonance of their own)."""
    w_nyq = math.pi / loops.ts
    w = np.logspace(-4, math.log10(w_nyq), points)
    w[-1] = w_nyq
    if loops.batched:
        return w
    step = _step(loops, points)
    mu, _, feed, _ = loops._modal
    roots = [1.0 + mu[0]]
    if feed[0] != 0.0:  # the compensator's zeros: eig(M - K [L 1] M / ([L 1] K))
        with np.errstate(all="ignore"):
            Z = loops.M - loops.K @ (loops.La @ loops.M) / feed[0]
            if np.all(np.isfinite(Z)):
                roots.append(np.linalg.eigvals(Z))
    extra = _resonances(np.concatenate(roots), loops.ts, step)
    return np.unique(np.concatenate([w, extra[(extra > w[0]) & (extra < w_nyq)]]))


def _narrow(poles: np.ndarray, ts: float, w: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(loop, lo, hi): brackets [rad/s] around each closed-loop pole whose dip of |1 + L| may be
    narrower than a few grid cells of ``step`` (log w; the grid's minima alone could miss it)."""
    rows, lo, hi = [], [], []
    narrow, theta, width = _narrow_roots(poles, step)
    pick = np.nonzero(narrow)
    if len(pick[0]):
        wr = theta[pick] / ts
        half = np.maximum(4.0 * width[pick], step)
        lo, hi = np.maximum(wr * np.exp(-half), w[0]), np.minimum(wr * np.exp(half), w[-1])  # within the grid's span
        keep = lo < hi
        rows, lo, hi = pick[0][keep], lo[keep], hi[keep]
    return np.asarray(rows, dtype=int), np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


def _margin_arrays(loops: Loops, points: int, sigma: float, whole_delays: bool, detail: bool,
                   modulus: bool = True) -> MarginArrays:
    ts = loops.ts
    N = len(loops)
    w_nyq = math.pi / ts
    w = _grid(loops, points)
    poles = loops.eigenvalues(np.ones(N))  # the closed loop's: the verdict, and where |1 + L| may dip
    radius = np.nanmax(np.abs(poles), axis=1)
    stable = radius < 1.0
    cs = ((0.0,) if modulus else ()) + ((sigma - 1.0) / 2.0,)  # the modulus margin's and the disk's distances
    # the grid's response, read in blocks of loops that stay in the cache: the sign changes of
    # |L|^2 - 1 (gain crossovers) and of Im L (phase crossovers, inside the grid; the Nyquist
    # point, L real, apart), L at Nyquist, and the grid's minima of each distance
    parts = loops.on_grid(w)
    block = max(1, BLOCK_POINTS // len(w))
    Lw = np.empty((N, len(w)), dtype=complex) if _FIGURES else None  # kept whole only for registered figures
    nyq_L = np.empty(N, dtype=complex)
    found_g, found_p, block_minima = [], [], []
    for a in range(0, N, block):
        rows = np.arange(a, min(N, a + block))
        Lb = loops.grid_response(parts, rows)
        r, j = _crossings(Lb.real * Lb.real + Lb.imag * Lb.imag - 1.0)
        found_g.append((r + a, j))
        r, j = _crossings(Lb.imag[:, :-1])
        found_p.append((r + a, j))
        nyq_L[rows] = Lb[:, -1]
        block_minima.append([(br + a, bj, bd, lr + a, lj) for br, bj, bd, lr, lj in _grid_minima(Lb, cs)])
        if Lw is not None:
            Lw[rows] = Lb
    gi, gj = (np.concatenate([f[q] for f in found_g]) for q in (0, 1))
    pi_, pj = (np.concatenate([f[q] for f in found_p]) for q in (0, 1))
    # gain and phase crossovers refined in one root search: one response a step for both
    rows_x, cols_x = np.concatenate([gi, pi_]), np.concatenate([gj, pj])
    is_gain = np.arange(len(rows_x)) < len(gi)

    def crossing(sel, x):
        L = loops.response(x[:, None], rows=rows_x[sel])[:, 0]
        return np.where(is_gain[sel], np.abs(L) - 1.0, L.imag)

    xw = _illinois(crossing, w[cols_x], w[cols_x + 1]) if len(rows_x) else np.array([])
    Lx = loops.response(xw[:, None], rows=rows_x)[:, 0] if len(rows_x) else np.array([], dtype=complex)
    gw, pw = xw[is_gain], xw[~is_gain]
    g_phase = np.degrees(np.angle(Lx[is_gain]))
    pL = Lx[~is_gain]
    # a phase crossover is a root of Im L with Re L < 0; Im L also changes sign through a pole on
    # the unit circle (a tone's: L unbounded there), which the search closes in on: not a crossover
    neg = (pL.real < 0) & (np.abs(pL.imag) <= PHASE_ROOT * np.abs(pL))
    pi_, pw, pL = pi_[neg], pw[neg], pL[neg]
    nyq = np.nonzero(nyq_L.real < 0)[0]
    pi_ = np.concatenate([pi_, nyq])
    pw = np.concatenate([pw, np.full(len(nyq), w_nyq)])
    pk = np.concatenate([1.0 / np.abs(pL), 1.0 / np.abs(nyq_L[nyq])])  # the critical gains
    real = np.isfinite(pk) & (pk > 0)  # (an overflowed response has none)
    crit = (pi_[real], pk[real], pw[real])
    k_low, w_low, k_high, w_high, scanned = _gain_edges(loops, *crit, stable)
    # the phase margin: the crossover nearest -180 degrees; the delay margin: the least lag to it
    pm, wgc = np.full(N, math.inf), np.full(N, math.nan)
    dist = np.abs(_wrap(180.0 + g_phase))
    t = _first_by_row(gi, N, dist, gw)
    pm[t >= 0], wgc[t >= 0] = dist[t[t >= 0]], gw[t[t >= 0]]
    lag = np.radians((g_phase + 180.0) % 360.0) / gw
    flip = np.nonzero(nyq_L.real > 1.0)[0]  # one sample, Ts, flips L(-1) > 1 onto the axis beyond -1
    lag_rows = np.concatenate([gi, flip])
    lag_s = np.concatenate([lag, np.full(len(flip), ts)])
    lag_w = np.concatenate([gw, np.full(len(flip), w_nyq)])
    t = _first_by_row(lag_rows, N, lag_s, lag_w)
    delay_s, w_delay = np.full(N, math.inf), np.full(N, math.nan)
    delay_s[t >= 0], w_delay[t >= 0] = lag_s[t[t >= 0]], lag_w[t[t >= 0]]
    d_int, bounded = (_delay_margins_int(loops, stable, delay_s) if whole_delays
                      else (np.full(N, math.nan), np.zeros(N, dtype=bool)))
    # the eigenvalues are the judge: d_int + 1 extra samples fail
    cut = stable & (d_int + 1 < delay_s / ts) & ~bounded
    delay_s[cut], w_delay[cut] = (d_int[cut] + 1) * ts, math.nan
    minima = [tuple(np.concatenate([m[c][q] for m in block_minima]) for q in range(5)) for c in range(len(cs))]
    found = _modulus(loops, minima, w, stable, cs=cs, dips=_narrow(poles, ts, w, _step(loops, points)))
    (mod, w_mod), (alpha, w_alpha) = found if modulus else ((np.full(N, math.nan), np.full(N, math.nan)), found[0])
    extra = _figures(Response(loops, w, Lw, stable)) if _FIGURES else {}
    pm, wgc, delay_s, w_delay = (np.where(stable, v, math.nan) for v in (pm, wgc, delay_s, w_delay))
    d_int = np.where(stable, d_int, math.nan)
    out = dict(stable=stable, spectral_radius=radius, k_low=k_low, k_high=k_high, gain_margin_low_rad_s=w_low,
               phase_crossover_rad_s=w_high, phase_margin_deg=pm, gain_crossover_rad_s=wgc, delay_margin_s=delay_s,
               delay_margin_rad_s=w_delay, delay_margin_int=d_int, delay_margin_int_bounded=bounded & stable,
               modulus_margin=mod, modulus_margin_rad_s=w_mod, disk_alpha=alpha, disk_rad_s=w_alpha, ts=ts,
               extra=MappingProxyType(extra))
    if not detail:
        return MarginArrays(**out)
    intervals = _gain_intervals(loops, crit[0], crit[1], stable)
    for i in np.nonzero(scanned)[0]:  # an edge the frequency analysis missed: the eigenvalues found it
        edge = (float(k_low[i]), float(k_high[i]))
        if edge not in intervals[i]:
            intervals[i] = sorted(intervals[i] + [edge])
    gsel, psel = _by_loop(gi, N), _by_loop(pi_, N)
    return MarginArrays(**out, gain_crossovers=[np.sort(gw[s]) for s in gsel],
                        phase_crossovers=[np.sort(pw[s]) for s in psel], gain_intervals=intervals)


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


def _delay_margins_int(loops: Loops, stable: np.ndarray, delay_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per loop (the most extra whole samples e such that the loop with 1..e extra samples is
    stable, whether that is only a lower bound): eigenvalues of the loop with each extra sample
    in turn, up to DELAY_SCAN_LIMIT; inf where |L| < 1 at every frequency (``delay_s`` inf: no
    delay destabilizes it, small gain), NaN for an unstable loop."""
    N = len(loops)
    out, bounded = np.full(N, math.nan), np.zeros(N, dtype=bool)
    out[stable & ~np.isfinite(delay_s)] = math.inf
    pending = np.nonzero(stable & np.isfinite(delay_s))[0]
    e = 1
    while len(pending) and e <= DELAY_SCAN_LIMIT:
        r = loops.spectral_radius(np.ones(len(pending)), rows=pending, extra=np.full(len(pending), e))
        fail = r >= 1.0
        out[pending[fail]] = float(e - 1)
        pending = pending[~fail]
        e += 1
    out[pending] = float(DELAY_SCAN_LIMIT)
    bounded[pending] = True
    return out, bounded


def _distance(L: np.ndarray, c: float) -> np.ndarray:
    """|1 + L| / |1 + c (1 + L)| = 1 / |S + c| with S = 1 / (1 + L): c = 0 gives the modulus
    margin's |1 + L|, c = (sigma - 1)/2 the disk margin's (Seiler, Packard and Gahinet, 2020)."""
    e = 1.0 + L
    return np.abs(e) / np.abs(1.0 + c * e)


def _grid_minima(Lw: np.ndarray, cs, keep: int = MINIMA_KEPT) -> list:
    """For each c of ``cs``, the grid's minima of :func:`_distance` (c) for every loop of ``Lw``
    (R, W): (row, column, distance squared) of each row's lowest point, and (row, column) of each
    row's ``keep`` lowest local minima (the grid's ends included), by row, lowest first."""
    er, ei = 1.0 + Lw.real, Lw.imag
    e2 = er * er + ei * ei  # |1 + L|^2: the grid's distances squared, in real arithmetic (the same minima)
    out = []
    for c in cs:
        dist = e2 / ((1.0 + c * er) ** 2 + (c * ei) ** 2) if c else e2
        mask = np.empty(dist.shape, dtype=bool)
        mask[:, 1:-1] = (dist[:, 1:-1] <= dist[:, :-2]) & (dist[:, 1:-1] <= dist[:, 2:])
        mask[:, 0] = dist[:, 0] <= dist[:, 1]
        mask[:, -1] = dist[:, -1] <= dist[:, -2]
        lr, lj = np.nonzero(mask)  # every local minimum on the grid (few a row)
        order = np.lexsort((dist[lr, lj], lr))  # by row, lowest first
        ro = lr[order]
        rank = np.arange(len(ro)) - np.searchsorted(ro, ro)
        low = order[rank < keep]  # each row's ``keep`` lowest local minima; the first is the grid's best
        best = order[rank == 0]
        out.append((lr[best], lj[best], dist[lr[best], lj[best]], lr[low], lj[low]))
    return out


def _modulus(loops: Loops, minima: list, w: np.ndarray, stable: np.ndarray, cs=(0.0,), dips=None) -> list:
    """For each c of ``cs``: (min over frequency of :func:`_distance` (c), its frequency) per
    loop as two arrays (NaN where unstable): the grid's lowest local minima (``minima``, from
    :func:`_grid_minima` of every loop) refined by Brent's method between their neighbours, and the
    brackets ``dips`` (loop, lo, hi) searched too, every c's refinements in one search."""
    N, W = len(loops), len(w)
    rows_s = np.nonzero(stable)[0]
    outs = [(np.full(N, math.nan), np.full(N, math.nan)) for _ in cs]
    if not len(rows_s):
        return outs
    pos = np.full(N, -1)
    pos[rows_s] = np.arange(len(rows_s))
    grids, picks = [], []  # the stable loops' minima, their rows as positions among the stable loops
    for br, bj, bd, lr, lj in minima:
        on, low = stable[br], stable[lr]
        grids.append((pos[br[on]], bj[on], bd[on]))
        picks.append((pos[lr[low]], lj[low]))
    d_rows, d_lo, d_hi = (np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)) if dips is None else dips
    on = pos[d_rows] >= 0  # the stable loops' dips
    d_sel, d_lo, d_hi = pos[d_rows[on]], d_lo[on], d_hi[on]
    brackets = []
    for c, (sel_r, j) in zip(cs, picks):
        brackets.append((np.concatenate([sel_r, d_sel]), np.concatenate([w[np.maximum(j - 1, 0)], d_lo]),
                         np.concatenate([w[np.minimum(j + 1, W - 1)], d_hi]), c))
    sel_all = np.concatenate([b[0] for b in brackets])
    c_all = np.concatenate([np.full(len(b[0]), float(b[3])) for b in brackets])
    rows_a = rows_s[sel_all]
    xw, fv = _brent_min(lambda sel, x: _distance(loops.response(x[:, None], rows=rows_a[sel])[:, 0], c_all[sel]),
                        np.concatenate([b[1] for b in brackets]), np.concatenate([b[2] for b in brackets]))
    at = 0
    for (val, freq), (br, bj, bd), (sel_r, _, _, _) in zip(outs, grids, brackets):
        best_v, best_w = np.full(len(rows_s), math.nan), np.full(len(rows_s), math.nan)
        best_v[br], best_w[br] = np.sqrt(bd), w[bj]  # the grid's own best stays a candidate (refinement only lowers it)
        t = _first_by_row(sel_r, len(rows_s), fv[at:at + len(sel_r)])  # each row's lowest refined value
        t_ok = np.nonzero(t >= 0)[0]
        cand_v, cand_w = fv[at + t[t_ok]], xw[at + t[t_ok]]
        lower = (cand_v < best_v[t_ok]) | np.isnan(best_v[t_ok])
        best_v[t_ok[lower]], best_w[t_ok[lower]] = cand_v[lower], cand_w[lower]
        at += len(sel_r)
        val[rows_s], freq[rows_s] = best_v, best_w
    return outs


def _gain_edges(loops: Loops, rows: np.ndarray, k: np.ndarray, w: np.ndarray, stable: np.ndarray):
    """Per loop, the edges of the interval of stable loop gains containing 1 from its critical
    gains ``k`` (the loop of each in ``rows``, its frequency in ``w``): from 1 outwards, the first
    critical gain whose just-outside gain (x (1 +- EDGE_CHECK)) is unstable by the eigenvalues
    and whose just-inside gain is stable (one that is not a boundary, stable on both sides, is
    passed over); where a just-inside gain is unstable, or a critical gain is exactly 1, the
    frequency analysis missed a crossing and an eigenvalue scan from 1 decides alone. Returns
    (k_low, w_low, k_high, w_high, scanned) arrays (w NaN when unknown; 0 / inf: no edge)."""
    N = len(loops)
    k_low, k_high = np.zeros(N), np.full(N, math.inf)
    w_low, w_high = np.full(N, math.nan), np.full(N, math.nan)
    order = np.lexsort((k, rows))
    ro, ko, wo = rows[order], k[order], w[order]
    start = np.searchsorted(ro, np.arange(N))
    end = np.searchsorted(ro, np.arange(N), side="right")
    hi = np.searchsorted(2 * ro + (ko > 1.0), 2 * np.arange(N) + 1)  # each loop's first critical gain above 1
    lo = hi - 1
    scan = stable & (lo >= start) & (ko[np.clip(lo, 0, max(len(ko) - 1, 0))] == 1.0) if len(ko) else np.zeros(N, bool)
    todo = {1: stable & ~scan, -1: stable & ~scan}  # the upper and the lower edge still sought
    for _ in range(int(np.max(end - start, initial=0)) + 1):
        tests_r, tests_k, asked = [], [], {}
        for sign, pos, lim in ((1, hi, end), (-1, lo, start)):
            todo[sign] &= (pos < lim) if sign > 0 else (pos >= lim)  # none left that way: no edge (0 / inf)
            r = asked[sign] = np.nonzero(todo[sign])[0]
            kk = ko[pos[r]]
            tests_r += [r, r]
            tests_k += [kk * (1.0 - sign * EDGE_CHECK), kk * (1.0 + sign * EDGE_CHECK)]  # inside, outside
        rr = np.concatenate(tests_r)
        if not len(rr):
            break
        rad = loops.spectral_radius(np.concatenate(tests_k), rows=rr)
        at = 0
        for sign, pos in ((1, hi), (-1, lo)):
            r = asked[sign]  # the loops this round's checks were asked for, that way
            inside, outside = rad[at:at + len(r)] < 1.0, rad[at + len(r):at + 2 * len(r)] < 1.0
            at += 2 * len(r)
            bad = ~inside
            scan[r[bad]] = True
            todo[-sign][r[bad]] = False  # the scan finds both edges
            edge = inside & ~outside
            e = r[edge]
            if sign > 0:
                k_high[e], w_high[e] = ko[pos[e]], wo[pos[e]]
            else:
                k_low[e], w_low[e] = ko[pos[e]], wo[pos[e]]
            todo[sign][r[bad | edge]] = False
            pos[r[inside & outside & ~scan[r]]] += sign  # not a boundary: the next critical gain that way
    scan_rows = np.nonzero(scan)[0]
    if len(scan_rows):
        found = _scan_edges(loops, scan_rows)
        k_low[scan_rows], k_high[scan_rows] = [lo_ for lo_, _ in found], [hi_ for _, hi_ in found]
        w_low[scan_rows], w_high[scan_rows] = math.nan, math.nan
    k_low[~stable], k_high[~stable] = 0.0, 0.0
    w_low[~stable], w_high[~stable] = math.nan, math.nan
    return k_low, w_low, k_high, w_high, scan


def _gain_intervals(loops: Loops, rows: np.ndarray, k: np.ndarray, stable: np.ndarray) -> list[list]:
    """Per loop: every interval of stable loop gains between its critical gains ``k`` (the loop
    of each in ``rows``), each classified by the eigenvalues at a gain inside it (adjacent stable
    ones merged)."""
    N = len(loops)
    tests_rows, tests_k, spans = [], [], []
    for i, sel in enumerate(_by_loop(rows, N)):
        bounds = [0.0] + sorted(set(k[sel].tolist())) + [math.inf]
        sp = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            t = 0.5 * b if a == 0.0 else (2.0 * a if not math.isfinite(b) else math.sqrt(a * b))
            sp.append((a, b, len(tests_k)))
            tests_rows.append(i)
            tests_k.append(t)
        spans.append(sp)
    r = loops.spectral_radius(np.array(tests_k), rows=np.array(tests_rows, dtype=int)) if tests_k else np.array([])
    intervals = []
    for i in range(N):
        merged = []
        for a, b, t in spans[i]:
            if r[t] < 1.0:
                if merged and merged[-1][1] == a:
                    merged[-1] = (merged[-1][0], b)
                else:
                    merged.append((a, b))
        intervals.append(merged)
    return intervals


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
    """Every margin of one loop (see the module docstring), crossovers refined by a root search; the
    disk margin of skew ``sigma``."""
    return margins_batch(Loops.of(loop), points, sigma)[0]
