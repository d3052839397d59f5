"""Fitting contact laws to a relaxation test (docs/method.md, "Identification"; the
paper's Sec. 3).

A force offset before contact is estimated (median force before the indentation starts)
and removed (:mod:`hcsynth.identify.data`).

- Laws linear in their parameters (elastic, Kelvin-Voigt, Maxwell, Kelvin-Boltzmann):
  least squares on moving-average-filtered derivatives, constrained to positive
  parameters (non-negative least squares); the regression columns are the law itself
  evaluated at unit parameters. The laws with dF/dt are then refined on the force
  *reconstructed from x alone* (the ODE integrated exactly for piecewise-linear x),
  kept if that lowers its error.
- Hunt-Crossley: a scan over beta (linear in K and lambda at fixed beta), then
  Levenberg-Marquardt on log-parameters (so K, lambda, beta > 0).

Reconstruction errors over the contact (MFE = mean |F - F_rec|, STD of F - F_rec) for
the whole test and its transient (first 0.8 s of contact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.laws import LAWS, MODEL_PARAMETERS, Contact
from .data import Relaxation

MODELS = tuple(MODEL_PARAMETERS)  # elastic, maxwell, kelvin_voigt, kelvin_boltzmann, hunt_crossley
TRANSIENT_S = 0.8
FILTER_S = 0.01  # moving-average window [s] (at least 3 samples)


def moving_average(v: np.ndarray, window: int) -> np.ndarray:
    """Centered moving average with edges padded by the end values."""
    if window <= 1:
        return v.copy()
    k = window // 2
    padded = np.concatenate([np.full(k, v[0]), v, np.full(k, v[-1])])
    return np.convolve(padded, np.ones(window) / window, mode="valid")[: len(v)]


def derivatives(t, v):
    """Moving-average-filtered signal and its derivative (uneven sampling allowed)."""
    dt = float(np.median(np.diff(t)))
    window = max(3, int(round(FILTER_S / dt)) | 1)
    vf = moving_average(v, window)
    return vf, np.gradient(vf, t)


def simulate_lag(t, x, F0: float, K: float, eta: float, lag: float) -> np.ndarray:
    """lag F' + F = K x + eta xd, integrated exactly for x piecewise linear between samples.

    On each interval the forcing is a + b s; with the particular solution a + b s - lag b,
    F(k+1) = d F(k) + c(k) with d = exp(-h/lag). Uniform sampling runs the recurrence as a
    filter (scipy.signal.lfilter), uneven sampling as a loop.
    """
    h = np.diff(t)
    v = np.diff(x) / h
    a = K * x[:-1] + eta * v
    b = K * v
    d = np.exp(-h / lag)
    c = (a + b * h - lag * b) - (a - lag * b) * d
    F = np.empty(len(t))
    F[0] = F0
    if np.allclose(h, h[0], rtol=1e-9, atol=0.0):
        from scipy.signal import lfilter

        F[1:], _ = lfilter([1.0], [1.0, -d[0]], c, zi=[d[0] * F0])
    else:
        for k in range(len(h)):
            F[k + 1] = d[k] * F[k] + c[k]
    return F


def reconstruct(model: str, p: dict, t, x, xd_f, F0: float = 0.0) -> np.ndarray:
    """The force each law predicts from the indentation alone (``xd_f``: its rate)."""
    contact = Contact(model, p)
    if contact.lag:
        k, eta = contact.linear_rhs()
        return simulate_lag(t, x, k * x[0] if k else F0, k, eta, contact.lag)
    return contact.rhs(np.maximum(x, 0.0), xd_f)


def _columns(model: str, x, xd, fixed: dict | None = None) -> tuple[list[str], list[np.ndarray]]:
    """The regression columns of a law at fixed nonlinear parameters: the law evaluated with
    one linear parameter 1 and the others 0 (its lag enters as -dF/dt, added by the caller)."""
    law = LAWS[model]
    fixed = fixed or {}
    names = [k for k in law.parameters if k not in fixed and k != law.lag]
    cols = [Contact(model, {**{n: float(n == k) for n in names}, **fixed}).rhs(x, xd) for k in names]
    return names, [np.broadcast_to(np.asarray(c, dtype=float), np.shape(x)) for c in cols]


@dataclass(frozen=True)
class Fit:
    model: str
    parameters: dict
    offset_n: float
    mfe_n: float
    std_n: float
    transient_mfe_n: float
    transient_std_n: float
    refined: bool
    bic: float  # n ln(mean e^2) + k ln n: error penalized by the parameter count
    abs_error: np.ndarray  # |F - F_rec| over the contact
    transient_abs_error: np.ndarray
    reconstruction: np.ndarray  # over the whole test (NaN before contact)

    def as_dict(self) -> dict:
        return {"model": self.model, "parameters": dict(self.parameters), "offset_n": self.offset_n,
                "mfe_n": self.mfe_n, "std_n": self.std_n, "transient_mfe_n": self.transient_mfe_n,
                "transient_std_n": self.transient_std_n, "bic": self.bic,
                "refined_on_reconstruction": self.refined}

    def contact(self) -> Contact:
        return Contact(self.model, dict(self.parameters))


def _nnls(A, b):
    from scipy.optimize import nnls

    scale = np.maximum(np.max(np.abs(A), axis=0), 1e-300)
    sol, _ = nnls(A / scale, b)
    return sol / scale


def fit(data: Relaxation, model: str) -> Fit:
    """Fit one law to a relaxation test (see the module docstring)."""
    from scipy.optimize import least_squares

    s = data.start
    t, x, F = data.t[s:], data.x[s:], data.F[s:]
    _, xd = derivatives(t, x)
    Ff, Fd = derivatives(t, F)
    on = contact_mask(F)
    tiny = 1e-12
    law = LAWS[model]
    if model == "hunt_crossley":
        p = _fit_hunt_crossley(x[on], xd[on], F[on])
    else:  # linear in the parameters: rhs - lag dF/dt = F on the filtered signals
        names, cols = _columns(model, x, xd)
        target = Ff if law.lag else F
        if law.lag:
            names, cols = names + [law.lag], cols + [-Fd]
        p = dict(zip(names, _nnls(np.column_stack(cols)[on], target[on])))
    p = {k: max(float(v), tiny) for k, v in p.items()}
    F0 = float(F[0])
    rate = np.gradient(x, t)  # the reconstruction sees the indentation's own rate, unfiltered

    def err(params):
        return (reconstruct(model, params, t, x, rate, F0) - F)[on]

    refined = False
    if model != "elastic":  # elastic least squares already fits the reconstruction
        names = MODEL_PARAMETERS[model]
        base = float(np.mean(np.abs(err(p))))
        best_p, best_e = p, base
        for start in _starts(model, p, x, F, t):
            try:
                with np.errstate(all="ignore"):
                    res = least_squares(lambda th: err(dict(zip(names, np.exp(th)))),
                                        np.log([start[k] for k in names]), method="trf", max_nfev=200)
            except (ValueError, FloatingPointError):
                continue
            cand = dict(zip(names, map(float, np.exp(res.x))))
            e_c = err(cand)
            if np.all(np.isfinite(e_c)) and float(np.mean(np.abs(e_c))) < best_e:
                best_p, best_e = cand, float(np.mean(np.abs(e_c)))
        if best_p is not p:
            p, refined = best_p, True
    rec = reconstruct(model, p, t, x, rate, F0)
    e = (F - rec)[on]
    window = (t - t[0] <= TRANSIENT_S)[on]
    full = np.full(len(data.t), np.nan)
    full[s:] = rec
    n, k = len(e), len(MODEL_PARAMETERS[model])
    bic = n * math.log(max(float(np.mean(e**2)), 1e-300)) + k * math.log(n)
    return Fit(model=model, parameters={k: float(p[k]) for k in MODEL_PARAMETERS[model]}, offset_n=data.offset,
               mfe_n=float(np.mean(np.abs(e))), std_n=float(np.std(e)), bic=bic,
               transient_mfe_n=float(np.mean(np.abs(e[window]))), transient_std_n=float(np.std(e[window])),
               refined=refined, abs_error=np.abs(e), transient_abs_error=np.abs(e[window]), reconstruction=full)


def _starts(model: str, p: dict, x, F, t) -> list[dict]:
    """Starting points of the refinement: the least-squares fit, and for the laws with a
    time constant a few time constants with stiffnesses from the data (a parameter pinned
    at zero by the least squares cannot recover from log(0))."""
    floor = 1e-9
    starts = [p]
    if model in ("kelvin_boltzmann", "maxwell"):
        k_static = max(float(np.dot(x, F) / max(np.dot(x, x), 1e-300)), floor)
        k_inst = max(float(np.max(F) / max(np.max(x), 1e-300)), k_static * 1.01)
        span = float(t[-1] - t[0])
        for tau in (0.01 * span, 0.1 * span, 0.5 * span):
            if model == "kelvin_boltzmann":
                starts.append({"K": k_static, "eta": tau * k_inst, "gamma": tau})
            else:
                starts.append({"b": tau * k_inst, "alpha": tau})
    return [{k: max(v, floor) for k, v in s.items()} for s in starts]


def contact_mask(F: np.ndarray) -> np.ndarray:
    """Samples in contact: all from the start of the indentation, except those after the
    force peak where it has fallen under 2 % of the peak: there the tissue has let go
    (or a law would pull), and no law describes the measurement."""
    peak = int(np.argmax(F))
    on = np.ones(len(F), dtype=bool)
    on[peak:] = F[peak:] > 0.02 * float(F[peak])
    return on


def _fit_hunt_crossley(x, xd, F) -> dict:
    """F = K x^beta + lambda x^beta xd: a beta scan for the start, then Levenberg-Marquardt."""
    from scipy.optimize import least_squares

    xp = np.maximum(x, 1e-300)
    best = None
    for beta in np.linspace(0.5, 3.0, 51):
        _, cols = _columns("hunt_crossley", xp, xd, {"beta": beta})
        A = np.column_stack(cols)
        K, lam = _nnls(A, F)
        r = float(np.sum((A @ [K, lam] - F) ** 2))
        if best is None or r < best[0]:
            best = (r, K, lam, beta)
    _, K, lam, beta = best
    lam = max(lam, 1e-9 * K)
    theta0 = np.log([K, lam, beta])

    def resid(th):
        k, la, be = np.exp(th)
        return Contact("hunt_crossley", {"K": k, "lambda": la, "beta": be}).rhs(xp, xd) - F

    with np.errstate(all="ignore"):
        res = least_squares(resid, theta0, method="lm", max_nfev=2000)
    K, lam, beta = np.exp(res.x)
    return {"K": K, "lambda": lam, "beta": beta}


def identify(path: str, model: str = "all", progress=None) -> tuple[Relaxation, list[Fit]]:
    """Load a test and fit one model or all of them."""
    from .data import load_csv

    data = load_csv(path)
    models = MODELS if model == "all" else (model,)
    fits = []
    for k, m in enumerate(models, 1):
        if progress:
            progress(f"[{k}/{len(models)}] fitting {m}")
        fits.append(fit(data, m))
    return data, fits
