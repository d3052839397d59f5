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
    n = A.shape[0]
    mats = z[:, None, None] * np.eye(n)[None] - A[None]
    rhs = np.broadcast_to(B.astype(complex), (len(z), n, 1))
    sol = np.linalg.solve(mats, rhs)
    return (C @ sol)[:, 0, 0] + D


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


def _bisect(f, lo: float, hi: float, iters: int = 80) -> float:
    """Root of the scalar function f on [lo, hi] (sign change), bisection in log w."""
    flo = f(lo)
    a, b = math.log(lo), math.log(hi)
    for _ in range(iters):
        mid = 0.5 * (a + b)
        fm = f(math.exp(mid))
        if (fm > 0) == (flo > 0):
            a, flo = mid, fm
        else:
            b = mid
    return math.exp(0.5 * (a + b))


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def _gain_interval(loop: Loop, critical: list[tuple[float, float]]) -> tuple[float, float, float | None]:
    """(k_low, k_high, frequency of k_low) from the critical gains (k, w) of the phase
    crossovers, each boundary confirmed by the closed loop's eigenvalues."""
    if not loop.stable(1.0):
        return 0.0, 0.0, None
    ks = sorted({k for k, _ in critical if k > 0})
    where = {k: w for k, w in critical}
    below = [k for k in ks if k < 1.0][::-1]
    above = [k for k in ks if k > 1.0]
    k_low, w_low = 0.0, None
    for i, k in enumerate(below):
        nxt = below[i + 1] if i + 1 < len(below) else 0.0
        if not loop.stable(0.5 * (k + nxt) if nxt else 0.5 * k):
            k_low, w_low = k, where[k]
            break
    k_high = math.inf
    for i, k in enumerate(above):
        nxt = above[i + 1] if i + 1 < len(above) else 2.0 * k
        if not loop.stable(0.5 * (k + nxt)):
            k_high = k
            break
    return k_low, k_high, w_low


def loop_margins(loop: Loop, points: int = 8000) -> Margins:
    """Every margin of ``loop`` (see the module docstring), crossovers refined by bisection."""
    ts = loop.ts
    w_nyq = math.pi / ts
    w = np.logspace(-4, math.log10(w_nyq), points)
    w[-1] = w_nyq

    def resp(x: float) -> complex:
        return complex(loop.response(np.array([x]))[0])

    Lw = loop.response(w)
    mag = np.abs(Lw) - 1.0
    gc = [_bisect(lambda x: abs(resp(x)) - 1.0, w[i], w[i + 1])
          for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]]
    if gc:
        wgc = max(gc)
        pm = _wrap(180.0 + math.degrees(np.angle(resp(wgc))))
        lags = [((math.degrees(np.angle(resp(x))) + 180.0) % 360.0, x) for x in gc]
        delay_s, w_delay = min((math.radians(deg) / x, x) for deg, x in lags)
    else:
        wgc, pm, delay_s, w_delay = None, math.inf, math.inf, None
    im = Lw.imag
    pc = []
    for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        if i + 1 == len(w) - 1 and abs(im[-1]) < 1e-12 * max(1.0, abs(Lw[-1])):
            continue  # the Nyquist point itself, handled below
        x = _bisect(lambda x: resp(x).imag, w[i], w[i + 1])
        if resp(x).real < 0:
            pc.append(x)
    if Lw[-1].real < 0:  # L(-1) is real: a phase crossover at pi/Ts
        pc.append(w_nyq)
    above = [x for x in pc if wgc is None or x > wgc]
    if above:
        wpc = min(above)
        gm = -20.0 * math.log10(abs(resp(wpc)))
    else:
        wpc, gm = None, math.inf
    k_low, k_high, w_low = _gain_interval(loop, [(1.0 / abs(resp(x)), x) for x in pc])
    dist = np.abs(1.0 + Lw)
    i = int(np.argmin(dist))
    return Margins(gain_margin_db=gm, phase_margin_deg=pm, gain_crossover_rad_s=wgc, phase_crossover_rad_s=wpc,
                   gain_margin_low_db=(-20.0 * math.log10(k_low) if k_low > 0 else None),
                   gain_margin_low_rad_s=w_low, gain_interval=(k_low, k_high),
                   delay_margin_s=delay_s, delay_margin_samples=delay_s / ts, delay_margin_rad_s=w_delay,
                   modulus_margin=float(dist[i]), modulus_margin_rad_s=float(w[i]),
                   gain_crossovers_rad_s=tuple(sorted(gc)), phase_crossovers_rad_s=tuple(sorted(pc)))
