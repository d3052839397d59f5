"""The engine's baseline: the lane-wise prototype of the paper's closed loop, written from its
description (the paper's HC p = 5 step printed element-wise over blocks of 512 tissues,
`-O3 -march=native`; the tissue law, x^beta as exp(beta log x), in its own translation unit
built with -ffast-math so that exp/log vectorize; the controller arithmetic without it).

It is independent of hcsynth's engine: its own C, printed here from the Design's matrices
(Mv = (I - K C_a)(Phi_a - I), ga = (I - K C_a) Gamma_a, the control law u = Lr r - [L 1] xa'),
the exact axis of the ideal robot, the shipped step's one finiteness check and saturation as
selects, and the mean absolute force error as its one metric (which bench compares with
the engine's: the two programs compute the same loops).
"""

from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path

import numpy as np

from hcsynth.backends.toolchain import c_compiler, run
from hcsynth.physics.axis import transitions

BLOCK = 512  # tissues a block

_TISSUE = r"""
#include <math.h>
/* F = x^beta (K + lambda xd) inside (x > 0), never pulling; x^beta = exp(beta log x) */
void proto_tissue(long n, const double *restrict x, const double *restrict xd, const double *restrict K,
                  const double *restrict lam, const double *restrict beta, double *restrict F)
{
    long l;
    for (l = 0; l < n; ++l) {
        const double in = x[l] > 0.0 ? x[l] : 1.0;
        const double f = exp(beta[l] * log(in)) * (K[l] + lam[l] * xd[l]);
        F[l] = (x[l] > 0.0 && f > 0.0) ? f : 0.0;
    }
}
"""

_LOOP = r"""
#include <math.h>
#define B %(block)d
void proto_tissue(long n, const double *x, const double *xd, const double *K, const double *lam,
                  const double *beta, double *F);

/* n tissues (a multiple of B), each `steps` samples from its equilibrium x0 at r0 (the step
 * to final[l] at step_time); mfe[l]: the mean |F - r| */
void proto_run(long n, long steps, double ts, double step_time, double r0, const double *restrict final,
               const double *restrict K, const double *restrict lam, const double *restrict beta,
               const double *restrict x0, double *restrict mfe)
{
    long b, k, l;
    static double x[B], xd[B], F[B], a0[B], a1[B], a2[B], u[B], acc[B];
    for (b = 0; b < n; b += B) {
        for (l = 0; l < B; ++l) {
            x[l] = x0[b + l];
            xd[l] = 0.0;
            acc[l] = 0.0;
        }
        for (k = 0; k < steps; ++k) {
            const int after = (double)k * ts >= step_time;
            proto_tissue(B, x, xd, K + b, lam + b, beta + b, F);
            if (k == 0) {
                for (l = 0; l < B; ++l) {
                    a0[l] = F[l];
                    a1[l] = 0.0;
                    a2[l] = 0.0;
                    u[l] = 0.0;
                }
            }
            for (l = 0; l < B; ++l) {
                const double y = F[l], r = after ? final[b + l] : r0;
                const double w = a2[l] + u[l], e0 = y - a0[l];
                const double n0 = a0[l] + (%(m00)s * a0[l] + %(m01)s * a1[l] + %(g0)s * w + %(k0)s * e0);
                const double n1 = a1[l] + (%(m10)s * a0[l] + %(m11)s * a1[l] + %(g1)s * w + %(k1)s * e0);
                const double n2 = a2[l] + (%(m20)s * a0[l] + %(m21)s * a1[l] + %(g2)s * w + %(k2)s * e0);
                double v = %(lr)s * r - (%(l0)s * n0 + %(l1)s * n1 + n2);
                const double check = (y - y) + (r - r) + (v - v) + (n0 - n0) + (n1 - n1) + (n2 - n2);
                const int ok = check == 0.0;
                v = v > %(umax)s ? %(umax)s : (v < -%(umax)s ? -%(umax)s : v);
                a0[l] = ok ? n0 : a0[l];
                a1[l] = ok ? n1 : a1[l];
                a2[l] = ok ? n2 : a2[l];
                u[l] = ok ? v : u[l];
                acc[l] += fabs(y - r);
                {
                    const double xn = %(e00)s * x[l] + %(e01)s * xd[l] + %(f0)s * u[l];
                    xd[l] = %(e10)s * x[l] + %(e11)s * xd[l] + %(f1)s * u[l];
                    x[l] = xn;
                }
            }
        }
        for (l = 0; l < B; ++l) {
            mfe[b + l] = acc[l] / (double)steps;
        }
    }
}
"""


def _lit(v: float) -> str:
    return repr(float(v))


def sources(d) -> tuple[str, str]:
    """(loop unit, tissue unit) of the paper design ``d`` (HC, no delay, steady-state gain)."""
    m = d.order + 1
    if m != 3 or d.time_varying or d.delay:
        raise ValueError("the prototype is the paper's HC step: 2 plant states, steady-state gain, no delay")
    Kf = np.asarray(d.kalman_gain, dtype=float).reshape(m, 1)
    IKC = np.eye(m) - Kf @ np.asarray(d.C_a, dtype=float).reshape(1, m)
    Mv = IKC @ np.asarray(d.Phi_a_minus_I, dtype=float)
    ga = IKC @ np.asarray(d.Gamma_a, dtype=float).reshape(m, 1)
    L = np.asarray(d.L, dtype=float).ravel()
    E, e = transitions("hunt_crossley", {"K": np.ones(1), "lambda": np.ones(1), "beta": np.ones(1)},
                       np.array([d.spec.velocity_damping]), d.sample_time)
    subs = {"block": BLOCK, "lr": _lit(d.Lr), "l0": _lit(L[0]), "l1": _lit(L[1]), "umax": _lit(d.spec.limits.u_max),
            **{f"m{i}{j}": _lit(Mv[i, j]) for i in range(3) for j in range(2)},
            **{f"g{i}": _lit(ga[i, 0] + 0.0) for i in range(3)}, **{f"k{i}": _lit(Kf[i, 0]) for i in range(3)},
            **{f"e{i}{j}": _lit(E[0, i, j]) for i in range(2) for j in range(2)},
            **{f"f{i}": _lit(e[0, i]) for i in range(2)}}
    # the active state enters as an input: Mv's third column is ga, so the step reads w = xa2 + u
    if not np.allclose(Mv[:, 2], ga[:, 0], rtol=1e-12, atol=0.0):
        raise ValueError("the prototype expects the active state to enter as the input does (w = xa2 + u)")
    return _LOOP % subs, _TISSUE


class Prototype:
    """The prototype compiled for the host (a shared library, loaded through ctypes)."""

    def __init__(self, d, work: Path | None = None, extra_flags: tuple = ()):
        loop, tissue = sources(d)
        self._tmp = tempfile.TemporaryDirectory(prefix="hcsynth-proto-")
        work = Path(self._tmp.name) if work is None else work
        (work / "loop.c").write_text(loop)
        (work / "tissue.c").write_text(tissue)
        cc = c_compiler()
        flags = ["-std=c99", "-O3", "-march=native", "-fPIC", *extra_flags]
        run([*cc, *flags, "-c", "loop.c", "-o", "loop.o"], cwd=str(work))
        run([*cc, *flags, "-ffast-math", "-c", "tissue.c", "-o", "tissue.o"], cwd=str(work))
        run([*cc, "-shared", "loop.o", "tissue.o", "-o", "proto.so", "-lm"], cwd=str(work))
        self._lib = ctypes.CDLL(str(work / "proto.so"))
        self.d = d

    def run(self, K, lam, beta, x0, final, steps: int) -> np.ndarray:
        """The mean |F - r| of each tissue (arrays of one length, padded here to whole blocks)."""
        n = len(K)
        nb = -(-n // BLOCK) * BLOCK
        pad = lambda a: np.ascontiguousarray(np.concatenate([a, np.repeat(a[:1], nb - n)]), dtype=float)  # noqa: E731
        args = [pad(np.asarray(a, dtype=float)) for a in (final, K, lam, beta, x0)]
        mfe = np.zeros(nb)
        ref = self.d.spec.simulation.reference
        dp = ctypes.POINTER(ctypes.c_double)
        self._lib.proto_run(ctypes.c_long(nb), ctypes.c_long(steps), ctypes.c_double(self.d.sample_time),
                            ctypes.c_double(ref.step_time), ctypes.c_double(ref.initial),
                            *[a.ctypes.data_as(dp) for a in args], mfe.ctypes.data_as(dp))
        return mfe[:n]
