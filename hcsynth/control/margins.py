"""Stability margins of the loop broken at the plant input (docs/method.md, "Margins").

The compensator D(z) from y to u is the AOB with the steady-state gain K and the
feedback u = -[L 1] xa (r = 0). With w(k) = xa(k-1):

    w(k+1) = M w(k) + K y(k),      M = (I - K C_a)(Phi_a - Gamma_a [L 1])
    u(k)   = -([L 1] M w(k) + [L 1] K y(k))

so u = -D(z) y with D(z) = [L 1] M (zI - M)^-1 K + [L 1] K, and the loop (negative
feedback convention) is L(z) = g z^-d D(z) G(z), G(z) = C (zI - Phi)^-1 Gamma, with g a
gain on the plant input (1: nominal) and d samples of loop delay (0: nominal). The
plant may be another than the one designed on (robustness: the true tissue).

The loop is type 2 (plant integrator and active state): its phase starts near -180
degrees and |L| may cross 1 several times. Reported (:class:`Margins`):

- the classical margins: the phase margin at the highest gain crossover, the gain
  margin at the first phase crossover above it (often the Nyquist frequency pi/Ts);
- the gain interval [k_low, k_high]: the factors on the loop gain between which the
  closed loop stays stable, found from the critical gains 1/|L| at every phase
  crossover and checked on the closed loop's eigenvalues; the lower gain margin is
  -20 log10 k_low (None when k_low = 0);
- the delay margin: the smallest extra delay that brings a gain crossover to -180
  degrees, min over crossovers of ((angle L + 180) mod 360) / w, in s and samples;
- the modulus margin: min |1 + L| over the frequencies up to Nyquist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Margins:
    gain_margin_db: float  # inf when the phase never crosses -180 deg above the gain crossover
    phase_margin_deg: float  # inf when |L| never crosses 1
    gain_crossover_rad_s: float | None
    phase_crossover_rad_s: float | None
    gain_margin_low_db: float | None  # how far the loop gain may fall [dB, > 0]; None: no lower limit
    gain_margin_low_rad_s: float | None  # the phase crossover of the lower limit
    gain_interval: tuple[float, float]  # (k_low, k_high): stable for k_low < k < k_high (k_high may be inf)
    delay_margin_s: float  # inf when |L| never crosses 1
    delay_margin_samples: float
    delay_margin_rad_s: float | None  # the gain crossover it is set by
    modulus_margin: float  # min |1 + L|
    modulus_margin_rad_s: float
    gain_crossovers_rad_s: tuple[float, ...]
    phase_crossovers_rad_s: tuple[float, ...]


def compensator_matrix(Phi_a, Gamma_a, C_a, L_aug, K) -> np.ndarray:
    """M = (I - K C_a)(Phi_a - Gamma_a [L 1]): the AOB's own dynamics with r = 0."""
    m = Phi_a.shape[0]
    return (np.eye(m) - K @ C_a) @ (Phi_a - Gamma_a @ L_aug)


def _tf(A, B, C, D, z: np.ndarray) -> np.ndarray:
    """C (zI - A)^-1 B + D at each complex z (SISO), batched."""
    return _tf_rows(A[None], B[None], C[None], np.array([D], dtype=float), np.asarray(z)[None])[0]


def _tf_rows(A, B, C, D, z: np.ndarray, chunk: int = 32) -> np.ndarray:
    """C (zI - A)^-1 B + D of R systems (A (R, n, n), B (R, n, 1), C (R, 1, n), D (R,)), each
    at its own points z (R, W); rows in chunks to bound the memory."""
    R, n = A.shape[0], A.shape[1]
    out = np.empty(z.shape, dtype=complex)
    eye = np.eye(n)
    for a in range(0, R, chunk):
        b = min(R, a + chunk)
        mats = z[a:b, :, None, None] * eye - A[a:b, None]
        rhs = np.broadcast_to(B[a:b, None].astype(complex), mats.shape[:-1] + (1,))
        out[a:b] = (C[a:b, None] @ np.linalg.solve(mats, rhs))[:, :, 0, 0] + D[a:b, None]
    return out


@dataclass(frozen=True)
class Loop:
    """The AOB loop broken at the plant input: compensator (M, K, [L 1]) and a plant
    (Phi, Gamma, C) at sample time ``ts``, with ``gain`` on the plant input and ``delay``
    samples between the command and the plant."""

    M: np.ndarray
    K: np.ndarray
    La: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    ts: float
    gain: float = 1.0
    delay: int = 0

    def response(self, w) -> np.ndarray:
        """L(e^{j w Ts}) at the angular frequencies ``w`` [rad/s]."""
        z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)) * self.ts)
        D = _tf(self.M, self.K, self.La @ self.M, float((self.La @ self.K)[0, 0]), z)
        G = _tf(self.Phi, self.Gamma, self.C, 0.0, z)
        return self.gain * D * G * z ** (-self.delay)

    def closed_loop_matrix(self, k: float = 1.0) -> np.ndarray:
        """The closed loop (r = 0) with the loop gain scaled by ``k``, on the state
        [x(k); u(k-d), ..., u(k-1); xa(k-1)]."""
        n, m, d = self.Phi.shape[0], self.M.shape[0], self.delay
        La, K, M, C = self.La, self.K, self.M, self.C
        size = n + d + m
        A = np.zeros((size, size))
        u_x, u_w = -(La @ K @ C)[0], -(La @ M)[0]  # u(k) = u_x x(k) + u_w w(k)
        g = k * self.gain * self.Gamma[:, 0]
        A[:n, :n] = self.Phi
        if d == 0:
            A[:n, :n] += np.outer(g, u_x)
            A[:n, n:] += np.outer(g, u_w)
        else:
            A[:n, n] = g  # the oldest command in the buffer reaches the plant
            for i in range(d - 1):
                A[n + i, n + i + 1] = 1.0
            A[n + d - 1, :n] = u_x
            A[n + d - 1, n + d:] = u_w
        A[n + d:, :n] = K @ C
        A[n + d:, n + d:] = M
        return A

    def stable(self, k: float = 1.0) -> bool:
        return bool(np.max(np.abs(np.linalg.eigvals(self.closed_loop_matrix(k)))) < 1.0)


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


def _horner(coef: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Polynomials ``coef`` (N, n+1) at points ``z`` (N, W)."""
    out = np.broadcast_to(coef[:, :1], z.shape).astype(complex)
    for j in range(1, coef.shape[1]):
        out = out * z + coef[:, j:j + 1]
    return out


@dataclass(frozen=True)
class Loops:
    """N loops sharing one compensator (M, K, [L 1]), or each with its own (M (N, m, m), K
    (N, m, 1), La (N, 1, m): a scheduled controller frozen at each loop's set-point): loop i
    has the plant (Phi[i], Gamma[i], C), the gain ``gain[i]`` on its input and ``delay[i]``
    samples of delay. G(z) is evaluated as num/den with den = det(zI - Phi) and
    num = det(zI - Phi + Gamma C) - den."""

    M: np.ndarray
    K: np.ndarray
    La: np.ndarray
    Phi: np.ndarray  # (N, n, n)
    Gamma: np.ndarray  # (N, n)
    C: np.ndarray  # (n,)
    ts: float
    gain: np.ndarray  # (N,)
    delay: np.ndarray  # (N,) int

    @classmethod
    def of(cls, loop: Loop) -> "Loops":
        return cls(M=loop.M, K=loop.K, La=loop.La, Phi=loop.Phi[None], Gamma=loop.Gamma[None, :, 0],
                   C=loop.C[0], ts=loop.ts, gain=np.array([float(loop.gain)]), delay=np.array([int(loop.delay)]))

    def __len__(self) -> int:
        return self.Phi.shape[0]

    @property
    def batched(self) -> bool:
        """True when every loop has its own compensator."""
        return np.ndim(self.M) == 3

    def compensator(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, K, [L 1]) of loop i."""
        return (self.M[i], self.K[i], self.La[i]) if self.batched else (self.M, self.K, self.La)

    def _polys(self):
        den = charpoly(self.Phi)
        num = charpoly(self.Phi - self.Gamma[:, :, None] * self.C[None, None, :]) - den
        return num, den

    def response(self, w, rows=None) -> np.ndarray:
        """L at frequencies ``w``: a grid (W,) for every loop, or (N, W) per loop; ``rows``
        picks loops (then ``w`` is (len(rows), W))."""
        num, den = self._polys_cached
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        shared = np.ndim(w) == 1  # one grid for every loop: the compensator once
        w = np.asarray(w, dtype=float)
        zc = np.exp(1j * w * self.ts)
        z = np.broadcast_to(zc, (len(rows),) + zc.shape[-1:]) if shared else zc
        if self.batched:
            M, K, La = self.M[rows], self.K[rows], self.La[rows]
            D = _tf_rows(M, K, La @ M, (La @ K)[:, 0, 0], z)
        else:
            D = _tf(self.M, self.K, self.La @ self.M, float((self.La @ self.K)[0, 0]), zc.ravel()).reshape(zc.shape)
        G = _horner(num[rows], z) / _horner(den[rows], z)
        return self.gain[rows, None] * D * G * z ** (-self.delay[rows, None])

    @property
    def _polys_cached(self):
        cache = self.__dict__.get("_polys_value")
        if cache is None:
            cache = self._polys()
            object.__setattr__(self, "_polys_value", cache)
        return cache

    def spectral_radius(self, k: np.ndarray, rows=None) -> np.ndarray:
        """max |eig| of each loop's closed loop with its loop gain scaled by ``k``."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        k = np.broadcast_to(np.asarray(k, dtype=float), rows.shape)
        out = np.empty(len(rows))
        for d in np.unique(self.delay[rows]):
            sel = np.nonzero(self.delay[rows] == d)[0]
            mats = np.stack([Loop(*self.compensator(i), Phi=self.Phi[i], Gamma=self.Gamma[i][:, None],
                                  C=self.C[None, :], ts=self.ts, gain=self.gain[i] * kk, delay=int(d))
                             .closed_loop_matrix() for i, kk in zip(rows[sel], k[sel])])
            out[sel] = np.max(np.abs(np.linalg.eigvals(mats)), axis=-1)
        return out


def _bisect_batch(f, lo: np.ndarray, hi: np.ndarray, iters: int = 80) -> np.ndarray:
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


def _wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def margins_batch(loops: Loops, points: int = 8000) -> list[Margins]:
    """Every margin of every loop of ``loops`` (see the module docstring)."""
    ts = loops.ts
    N = len(loops)
    w_nyq = math.pi / ts
    w = np.logspace(-4, math.log10(w_nyq), points)
    w[-1] = w_nyq
    Lw = loops.response(w)  # (N, W)

    def crossings(values):
        i, j = np.nonzero(np.sign(values[:, :-1]) != np.sign(values[:, 1:]))
        return i, j

    def at(rows, x):
        return loops.response(x[:, None], rows=rows)[:, 0]

    # gain crossovers |L| = 1
    gi, gj = crossings(np.abs(Lw) - 1.0)
    gw = _bisect_batch(lambda x: np.abs(at(gi, x)) - 1.0, w[gj], w[gj + 1]) if len(gi) else np.array([])
    g_phase = np.degrees(np.angle(at(gi, gw))) if len(gi) else np.array([])
    # phase crossovers: Im L = 0 with Re L < 0 (the Nyquist point, where L is real, apart)
    im = Lw.imag
    pi_, pj = crossings(im)
    keep = ~((pj + 1 == len(w) - 1) & (np.abs(im[pi_, -1]) < 1e-12 * np.maximum(1.0, np.abs(Lw[pi_, -1]))))
    pi_, pj = pi_[keep], pj[keep]
    pw = _bisect_batch(lambda x: at(pi_, x).imag, w[pj], w[pj + 1]) if len(pi_) else np.array([])
    pL = at(pi_, pw) if len(pi_) else np.array([], dtype=complex)
    neg = pL.real < 0
    pi_, pw, pL = pi_[neg], pw[neg], pL[neg]
    nyq = np.nonzero(Lw[:, -1].real < 0)[0]
    pi_ = np.concatenate([pi_, nyq])
    pw = np.concatenate([pw, np.full(len(nyq), w_nyq)])
    pL = np.concatenate([pL, Lw[nyq, -1]])
    # per loop
    radius1 = loops.spectral_radius(np.ones(N))
    out = []
    crit_all = []
    for i in range(N):
        gsel = gi == i
        gc, gph = gw[gsel], g_phase[gsel]
        if len(gc):
            top = int(np.argmax(gc))
            wgc = float(gc[top])
            pm = float(_wrap(180.0 + gph[top]))
            lags = np.radians((gph + 180.0) % 360.0) / gc
            t = int(np.argmin(lags))
            delay_s, w_delay = float(lags[t]), float(gc[t])
        else:
            wgc, pm, delay_s, w_delay = None, math.inf, math.inf, None
        psel = pi_ == i
        pc, pLc = pw[psel], pL[psel]
        order = np.argsort(pc)
        pc, pLc = pc[order], pLc[order]
        above = pc > wgc if wgc is not None else np.ones(len(pc), bool)
        if above.any():
            j = int(np.nonzero(above)[0][0])
            wpc, gm = float(pc[j]), float(-20.0 * math.log10(abs(pLc[j])))
        else:
            wpc, gm = None, math.inf
        crit_all.append(sorted({(float(1.0 / abs(v)), float(x)) for v, x in zip(pLc, pc)}))
        dist = np.abs(1.0 + Lw[i])
        m = int(np.argmin(dist))
        out.append(dict(gain_margin_db=gm, phase_margin_deg=pm, gain_crossover_rad_s=wgc, phase_crossover_rad_s=wpc,
                        delay_margin_s=delay_s, delay_margin_samples=delay_s / ts, delay_margin_rad_s=w_delay,
                        modulus_margin=float(dist[m]), modulus_margin_rad_s=float(w[m]),
                        gain_crossovers_rad_s=tuple(float(x) for x in np.sort(gc)),
                        phase_crossovers_rad_s=tuple(float(x) for x in pc)))
    lows, highs = _gain_intervals(loops, crit_all, radius1 < 1.0)
    result = []
    for i in range(N):
        (k_low, w_low), k_high = lows[i], highs[i]
        result.append(Margins(gain_margin_low_db=(-20.0 * math.log10(k_low) if k_low > 0 else None),
                              gain_margin_low_rad_s=w_low, gain_interval=(k_low, k_high), **out[i]))
    return result


def _gain_intervals(loops: Loops, critical: list, stable: np.ndarray):
    """Per loop, (k_low, its frequency) and k_high: walk the critical gains 1/|L| of the
    phase crossovers away from 1 until the closed loop (eigenvalues) loses stability."""
    N = len(loops)
    lows = [(0.0, None) if stable[i] else (0.0, None) for i in range(N)]
    highs = [math.inf if stable[i] else 0.0 for i in range(N)]
    below = [[c for c in critical[i] if c[0] < 1.0][::-1] if stable[i] else [] for i in range(N)]
    above = [[c for c in critical[i] if c[0] > 1.0] if stable[i] else [] for i in range(N)]
    for side, lists in (("low", below), ("high", above)):
        pos = [0] * N
        pending = [i for i in range(N) if lists[i]]
        while pending:
            tests = []
            for i in pending:
                ks = lists[i]
                k = ks[pos[i]][0]
                if side == "low":
                    nxt = ks[pos[i] + 1][0] if pos[i] + 1 < len(ks) else 0.0
                    tests.append(0.5 * (k + nxt) if nxt else 0.5 * k)
                else:
                    nxt = ks[pos[i] + 1][0] if pos[i] + 1 < len(ks) else 2.0 * k
                    tests.append(0.5 * (k + nxt))
            radius = loops.spectral_radius(np.array(tests), rows=np.array(pending))
            still = []
            for i, r in zip(pending, radius):
                if r >= 1.0:  # unstable past this critical gain: it bounds the interval
                    k, x = lists[i][pos[i]]
                    if side == "low":
                        lows[i] = (k, x)
                    else:
                        highs[i] = k
                else:
                    pos[i] += 1
                    if pos[i] < len(lists[i]):
                        still.append(i)
            pending = still
    return lows, highs


def loop_margins(loop: Loop, points: int = 8000) -> Margins:
    """Every margin of one loop (see the module docstring), crossovers refined by bisection."""
    return margins_batch(Loops.of(loop), points)[0]
