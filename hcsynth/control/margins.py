"""Stability margins of the loop broken at the plant input (docs/method.md, "Margins").

The compensator D(z) from y to u is the AOB with the steady-state gain
K and the feedback u = -[L 1] xa (r = 0). With w(k) = xa(k-1):

    w(k+1) = M w(k) + K y(k),      M = (I - K C_a)(Phi_a - Gamma_a [L 1])
    u(k)   = -([L 1] M w(k) + [L 1] K y(k))

so u = -Dp(z) y with Dp(z) = [L 1] M (zI - M)^-1 K + [L 1] K, and the loop (negative
feedback convention) is L(z) = Dp(z) G(z), G(z) = C (zI - Phi)^-1 Gamma.

The loop is type 2 (plant integrator and active state): its phase starts near -180
degrees and |L| may cross 1 several times. The classical margins are taken at the
highest gain crossover; the gain margin at the first phase crossover above it,
which may be the Nyquist frequency pi/Ts.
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


def loop_response(dp, Phi_a, Gamma_a, C_a, L_aug, K, w: np.ndarray) -> np.ndarray:
    """L(e^{j w Ts}) at the angular frequencies ``w`` [rad/s]."""
    z = np.exp(1j * np.asarray(w, dtype=float) * dp.sample_time)
    M = compensator_matrix(Phi_a, Gamma_a, C_a, L_aug, K)
    Dp = _tf(M, K, L_aug @ M, float((L_aug @ K)[0, 0]), z)
    G = _tf(dp.Phi, dp.Gamma, dp.C, 0.0, z)
    return Dp * G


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


def loop_margins(dp, Phi_a, Gamma_a, C_a, L_aug, K, points: int = 8000) -> Margins:
    """Gain margin [dB], phase margin [deg] and their crossover frequencies [rad/s]."""
    w_nyq = math.pi / dp.sample_time
    w = np.logspace(-4, math.log10(w_nyq), points)
    w[-1] = w_nyq

    def resp(x: float) -> complex:
        return complex(loop_response(dp, Phi_a, Gamma_a, C_a, L_aug, K, np.array([x]))[0])

    Lw = loop_response(dp, Phi_a, Gamma_a, C_a, L_aug, K, w)
    mag = np.abs(Lw) - 1.0
    gc = [_bisect(lambda x: abs(resp(x)) - 1.0, w[i], w[i + 1])
          for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]]
    if gc:
        wgc = max(gc)
        pm = 180.0 + math.degrees(np.angle(resp(wgc)))
        pm = (pm + 180.0) % 360.0 - 180.0
    else:
        wgc, pm = None, math.inf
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
    return Margins(gain_margin_db=gm, phase_margin_deg=pm, gain_crossover_rad_s=wgc, phase_crossover_rad_s=wpc)
