"""A toy margin added through docs/extending.md, "A margin": one file (and its description,
the Figure's ``description``, in docs/method.md's list of registered margins when it ships).

The gain margin with one more sample of delay: how far the loop gain may grow, were the
loop one sample slower than analysed, before it loses stability. Judged by eigenvalues
only: the closed loop with the extra sample is scanned in loop gain from 1 up (ratio 1.05,
to 1000) until it is unstable, and the edge is bisected between the last stable and the
first unstable gain. Undefined (NaN) when the slower loop is unstable at its own gain.
"""

import math

import numpy as np

from hcsynth.control.margins import Figure, register_margin

RATIO, TOP, ITERATIONS = 1.05, 1e3, 50


def _compute(resp):
    loops = resp.loops
    n = len(loops)
    rows = np.arange(n)
    one = np.ones(n, dtype=int)
    stable_at_1 = loops.spectral_radius(np.ones(n), rows, extra=one) < 1.0
    lo = np.where(stable_at_1, 1.0, np.nan)
    hi = np.full(n, np.inf)
    k = 1.0
    open_ = stable_at_1.copy()
    while open_.any() and k < TOP:  # bounded: log(TOP)/log(RATIO) steps
        k *= RATIO
        sel = np.nonzero(open_)[0]
        bad = loops.spectral_radius(np.full(len(sel), k), sel, extra=one[sel]) >= 1.0
        hi[sel[bad]] = k
        lo[sel[~bad]] = k
        open_[sel[bad]] = False
    edge = np.isfinite(hi)
    sel = np.nonzero(edge)[0]
    a, b = lo[sel].copy(), hi[sel].copy()
    for _ in range(ITERATIONS):
        mid = np.sqrt(a * b)
        bad = loops.spectral_radius(mid, sel, extra=one[sel]) >= 1.0
        b = np.where(bad, mid, b)
        a = np.where(bad, a, mid)
    out = np.where(stable_at_1, math.inf, np.nan)
    out[sel] = 20.0 * np.log10(a)  # the largest gain found stable
    return out


NEXT_SAMPLE = register_margin(Figure(
    name="gain_margin_next_sample_db", unit="dB", label="GM with one more sample of delay =",
    description="the gain margin the loop would have with one more sample of delay (eigenvalues, "
                "scanned in gain and bisected)",
    compute=_compute))
