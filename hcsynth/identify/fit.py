"""Fitting contact laws to a relaxation test (docs/method.md, "Identification"; the
paper's Sec. 3).

The contact point, force offset and noise and the protocol's phases come from
:mod:`hcsynth.identify.data`. Every law is fitted the same way, in two steps:

1. A start: laws linear in their parameters (elastic, Kelvin-Voigt, Maxwell,
   Kelvin-Boltzmann) by non-negative least squares on moving-average-filtered
   derivatives, the regression columns being the law itself at unit parameters (and
   ``-dF/dt`` for a lag); Hunt-Crossley and qlv the same at each beta of a scan.
2. The fit of the force *reconstructed from x alone* (:func:`reconstruct`), by bounded
   least squares over log-parameters from that start and a few others; when the test
   approaches the tissue first, the surface position is fitted too, between the indenter
   at rest and the sample where the force left the noise (a stiffening tissue's force
   rises out of the noise after the true contact). Each linear
   parameter is searched as the share of the force its term carries (between 1e-4 and
   1e4), a time constant between half a sample and 100 test durations, beta in
   [0.2, 6]: a parameter that ends at a bound is reported and the fit marked degenerate.

Reported: the reconstruction's MFE = mean |F - F_rec| and STD over the contact and per
phase; the effective sample size of the autocorrelated residual (AR(1)); standard errors
and 95 % intervals of the parameters from the Jacobian, inflated by n / n_eff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.laws import LAWS, MODEL_PARAMETERS, Contact
from .data import Relaxation
from .data import load_csv



def models() -> tuple[str, ...]:
    """Every registered law (``--model all``): elastic, maxwell, kelvin_voigt, kelvin_boltzmann,
    hunt_crossley, qlv and any added with :func:`hcsynth.physics.laws.register_law`."""
    return tuple(MODEL_PARAMETERS)


PHASES = ("ramp", "hold", "unload")
FILTER_S = 0.01  # moving-average window [s] (at least 3 samples)
SHARE_BOUNDS = (1e-4, 1e4)  # a linear parameter's term: its share of the force (RMS over RMS)
EXPONENT_BOUNDS = (0.2, 6.0)
LAG_BOUNDS = (0.5, 100.0)  # a time constant: from half a sample time to 100 test durations
AT_BOUND = math.log(1.01)  # within 1 % of a bound is at it
QUADRATURE = np.polynomial.legendre.leggauss(4)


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


def _recurrence(F0: float, d: np.ndarray, c: np.ndarray) -> np.ndarray:
    """F(0) = F0, F(k+1) = d(k) F(k) + c(k): a filter for a constant d, else a loop."""
    F = np.empty(len(c) + 1)
    F[0] = F0
    if np.allclose(d, d[0], rtol=1e-9, atol=0.0):
        from scipy.signal import lfilter

        F[1:], _ = lfilter([1.0], [1.0, -d[0]], c, zi=[d[0] * F0])
    else:
        for k in range(len(c)):
            F[k + 1] = d[k] * F[k] + c[k]
    return F


def simulate_lag(t, x, F0: float, K: float, eta: float, lag: float) -> np.ndarray:
    """lag F' + F = K x + eta xd, integrated exactly for x piecewise linear between samples.

    On each interval the forcing is a + b s; with the particular solution a + b s - lag b,
    F(k+1) = d F(k) + c(k) with d = exp(-h/lag).
    """
    h = np.diff(t)
    v = np.diff(x) / h
    a = K * x[:-1] + eta * v
    b = K * v
    d = np.exp(-h / lag)
    c = (a + b * h - lag * b) - (a - lag * b) * d
    return _recurrence(F0, d, c)


def simulate_strain_lag(t, x, F0: float, contact: Contact) -> np.ndarray:
    """lag F' + F = K g(x) + eta dg/dt for a strain law (qlv: g = x^beta), x piecewise linear.

    With F = (eta/lag) g + w the relaxing part obeys lag w' + w = (K - eta/lag) g: over each
    interval w(k+1) = d w(k) + (K - eta/lag)/lag int_0^h exp(-(h-s)/lag) g(x(s)) ds, the integral
    by 4-point Gauss-Legendre on sub-intervals no longer than lag / 4 (at most 64), so the
    exponential is resolved whatever the time constant (relative error under 1e-9 for smooth g).
    """
    K, eta = contact.strain_rhs()
    lag = contact.lag
    h = np.diff(t)
    v = np.diff(x) / h
    m = int(min(64, max(1, math.ceil(4.0 * float(np.max(h)) / lag))))
    nodes, weights = QUADRATURE
    # sub-interval j of m: s = h (j + (node + 1) / 2) / m
    frac = ((np.arange(m)[:, None] + (nodes[None, :] + 1.0) / 2.0) / m).ravel()
    wts = np.tile(weights / (2.0 * m), m)
    uniform = np.allclose(h, h[0], rtol=1e-9, atol=0.0)
    s = (h[:1] if uniform else h)[:, None] * frac[None, :]
    kernel = wts[None, :] * np.exp(-((h[:1] if uniform else h)[:, None] - s) / lag)  # one row when uniform
    g = contact.strain(x[:-1, None] + v[:, None] * s)
    integral = h * np.sum(kernel * g, axis=1)
    inst = eta / lag
    gx = contact.strain(x)
    w = _recurrence(F0 - inst * float(gx[0]), np.exp(-h / lag), (K - inst) / lag * integral)
    return inst * gx + w


def reconstruct(model: str, p: dict, t, x, rate, F0: float | None = None) -> np.ndarray:
    """The force each law predicts from the indentation alone (``rate``: its rate). A lag law
    starts from ``F0``, or relaxed at the first sample when None."""
    contact = Contact(model, p)
    if contact.lag:
        if F0 is None:
            F0 = float(contact.rhs(max(float(x[0]), 0.0), 0.0)) if contact.law.designable else 0.0
        if contact.law.strain is not None:
            return simulate_strain_lag(t, x, F0, contact)
        k, eta = contact.strain_rhs()
        return simulate_lag(t, x, F0, k, eta, contact.lag)
    return contact.rhs(np.maximum(x, 0.0), rate)


def _columns(model: str, x, xd, fixed: dict | None = None) -> tuple[list[str], list[np.ndarray]]:
    """The regression columns of a law at fixed nonlinear parameters: the law evaluated with
    one linear parameter 1 and the others 0 (its lag enters as -dF/dt, added by the caller)."""
    law = LAWS[model]
    fixed = fixed or {}
    names = [k for k in law.parameters if k not in fixed and k != law.lag]
    with np.errstate(all="ignore"):
        cols = [Contact(model, {**{n: float(n == k) for n in names}, **fixed}).rhs(x, xd) for k in names]
    return names, [np.nan_to_num(np.broadcast_to(np.asarray(c, dtype=float), np.shape(x))) for c in cols]


@dataclass(frozen=True)
class Fit:
    model: str
    parameters: dict
    offset_n: float
    mfe_n: float
    std_n: float
    phases: dict  # name -> {"samples", "mfe_n", "std_n"} (None errors for an empty phase)
    refined: bool
    bic: float  # n_eff ln(mean e^2) + k ln n_eff
    n_eff: float  # effective sample size of the residual (AR(1))
    lag1_autocorrelation: float
    standard_errors: dict  # same units as the parameters (inf: not identifiable)
    ci95: dict  # name -> (low, high)
    at_bound: tuple  # parameters at a search bound
    abs_error: np.ndarray  # |F - F_rec| over the contact
    phase_abs_error: dict = field(default_factory=dict)
    residual: np.ndarray = None  # F - F_rec over the whole test (NaN where not fitted)
    reconstruction: np.ndarray = None  # over the whole test (NaN before contact)
    surface_m: float = 0.0  # the fitted surface position (machine coordinates) [m]
    surface_se_m: float = 0.0  # its standard error (0: fixed, the test starts in contact)
    free_values: int = 0  # the fitted values: the parameters, and the surface when it was fitted

    @property
    def degenerate(self) -> bool:
        """A parameter at a search bound or not identifiable: the law reduces to a simpler one."""
        return bool(self.at_bound) or not all(math.isfinite(v) for v in self.standard_errors.values())

    def as_dict(self) -> dict:
        return {"model": self.model, "parameters": dict(self.parameters), "offset_n": self.offset_n,
                "mfe_n": self.mfe_n, "std_n": self.std_n, "phases": {k: dict(v) for k, v in self.phases.items()},
                "bic": self.bic, "n_eff": self.n_eff, "lag1_autocorrelation": self.lag1_autocorrelation,
                "standard_errors": dict(self.standard_errors),  # inf: not identifiable (null in JSON)
                "ci95": {k: [a, b] for k, (a, b) in self.ci95.items()},
                "at_bound": list(self.at_bound), "degenerate": self.degenerate, "surface_m": self.surface_m,
                "surface_standard_error_m": self.surface_se_m,
                "refined_on_reconstruction": self.refined}

    def contact(self) -> Contact:
        return Contact(self.model, dict(self.parameters))


def _nnls(A, b):
    from scipy.optimize import nnls

    scale = np.maximum(np.max(np.abs(A), axis=0), 1e-300)
    sol, _ = nnls(A / scale, b)
    return sol / scale


def contact_mask(t: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Samples in contact: all from the start of the indentation up to where, after the force
    peak, the force (averaged over 50 ms) first falls under 2 % of the peak: there the tissue
    has let go (or a law would pull), and no law describes the measurement. One cut, not a
    choice of samples by their noisy force (which would bias the fit)."""
    dt = float(np.median(np.diff(t)))
    smooth = moving_average(F, max(3, int(round(0.05 / dt)) | 1))
    peak = int(np.argmax(smooth))
    on = np.ones(len(F), dtype=bool)
    low = np.nonzero(smooth[peak:] < 0.02 * float(smooth[peak]))[0]
    if len(low):
        on[peak + int(low[0]):] = False
    return on


def _linear_start(model: str, x, xd, F, Ff, Fd, on, fixed=None) -> tuple[dict, float]:
    """Non-negative least squares on the filtered signals: (parameters, squared residual)."""
    law = LAWS[model]
    names, cols = _columns(model, x, xd, fixed)
    target = Ff if law.lag else F
    if law.lag:
        names, cols = names + [law.lag], cols + [-Fd]
    A = np.column_stack(cols)[on]
    sol = _nnls(A, target[on])
    return {**(fixed or {}), **dict(zip(names, map(float, sol)))}, float(np.sum((A @ sol - target[on]) ** 2))


def _start(model: str, x, xd, F, Ff, Fd, on) -> dict:
    """The least-squares start; laws with an exponent scan it (linear in the others at a fixed
    exponent; several exponents are scanned together)."""
    exponents = LAWS[model].exponents
    if not exponents:
        return _linear_start(model, x, xd, F, Ff, Fd, on)[0]
    xp = np.maximum(x, 0.0)
    best = min((_linear_start(model, xp, xd, F, Ff, Fd, on, {e: float(b) for e in exponents})
                for b in np.linspace(0.5, 4.0, 36)), key=lambda r: r[1])
    return best[0]


class _Search:
    """The bounded search space of one law on one test (see the module docstring): the law's
    log-parameters, and the surface position when the test has an approach before contact."""

    def __init__(self, model: str, t, x, F, on, F0, surface: tuple[float, float] | None):
        self.model, self.t, self.x, self.F, self.on, self.F0 = model, t, x, F, on, F0
        self.names = MODEL_PARAMETERS[model]
        self.kinds = LAWS[model].kinds
        self.surface = surface  # (low, high) of the surface position in x's coordinates, or None: at 0
        self.rms = max(float(np.sqrt(np.mean(F[on] ** 2))), 1e-300)
        dt, span = float(np.median(np.diff(t))), float(t[-1] - t[0])
        self.fixed_bounds = {"lag": (math.log(LAG_BOUNDS[0] * dt), math.log(LAG_BOUNDS[1] * span)),
                             "exponent": tuple(map(math.log, EXPONENT_BOUNDS))}
        self._base = self.indentation(0.0)

    def indentation(self, c: float):
        """(indentation, its rate) with the surface at c."""
        d = np.maximum(self.x - c, 0.0)
        return d, np.gradient(d, self.t)

    def _shares(self, p: dict) -> dict:
        """RMS of each linear parameter's column at p's nonlinear parameters, over the force's
        (on the indentation from the detected surface)."""
        fixed = {k: p[k] for k in self.names if self.kinds[k] == "exponent"}
        names, cols = _columns(self.model, *self._base, fixed)
        with np.errstate(all="ignore"):  # overflow: an infinite share, whose bound excludes the parameter
            return {k: min(max(float(np.sqrt(np.mean(c[self.on] ** 2))) / self.rms, 1e-300), 1e300)
                    for k, c in zip(names, cols)}

    def to_theta(self, p: dict, c: float = 0.0) -> np.ndarray:
        """Search variables: log beta and log lag as they are, a linear parameter as log of its
        share, then the surface (when free)."""
        shares = self._shares(p)
        th = [math.log(max(p[k], 1e-300)) + (math.log(shares[k]) if self.kinds[k] == "linear" else 0.0)
              for k in self.names]
        return np.array(th + ([c] if self.surface else []))

    def split(self, theta) -> tuple[dict, float]:
        """(law parameters, surface) of search variables."""
        p = {k: math.exp(float(v)) for k, v in zip(self.names, theta) if self.kinds[k] != "linear"}
        shares = self._shares({**{k: 1.0 for k in self.names}, **p})
        for k, v in zip(self.names, theta):
            if self.kinds[k] == "linear":
                p[k] = math.exp(float(v)) / shares[k]
        return {k: p[k] for k in self.names}, (float(theta[len(self.names)]) if self.surface else 0.0)

    def theta_bounds(self):
        lo = [math.log(SHARE_BOUNDS[0]) if self.kinds[k] == "linear" else self.fixed_bounds[self.kinds[k]][0]
              for k in self.names]
        hi = [math.log(SHARE_BOUNDS[1]) if self.kinds[k] == "linear" else self.fixed_bounds[self.kinds[k]][1]
              for k in self.names]
        if self.surface:
            lo, hi = lo + [self.surface[0]], hi + [self.surface[1]]
        return np.array(lo), np.array(hi)

    def reconstruction(self, p: dict, c: float = 0.0) -> np.ndarray:
        d, rate = self.indentation(c)
        with np.errstate(all="ignore"):
            return reconstruct(self.model, p, self.t, d, rate, self.F0)

    def residual(self, p: dict, c: float = 0.0) -> np.ndarray:
        return (self.reconstruction(p, c) - self.F)[self.on]


def _lag_starts(model: str, p: dict, x, F, t) -> list[dict]:
    """Starts with a few time constants and stiffnesses from the data (a parameter pinned at
    zero by the least squares cannot recover from log(0)): the law's stiffness at the static
    slope, its other linear parameters at tau times the instantaneous one (Maxwell has no
    static stiffness: all of them), each exponent kept."""
    law = LAWS[model]
    if not law.lag:
        return []
    beta = next((p[e] for e in law.exponents if e in p), 1.0)
    g = np.maximum(x, 0.0) ** beta
    k_static = float(np.dot(g, F) / max(np.dot(g, g), 1e-300))
    k_inst = max(float(np.max(F) / max(np.max(g), 1e-300)), k_static * 1.01)
    span = float(t[-1] - t[0])
    out = []
    static = law.stiffness if law.designable else None
    for tau in (0.01 * span, 0.1 * span, 0.5 * span):
        out.append({**p, **{k: k_static if k == static else tau * k_inst for k in law.parameters
                            if law.kinds[k] == "linear"}, law.lag: tau})
    return out


def fit(data: Relaxation, model: str) -> Fit:
    """Fit one law to a relaxation test (see the module docstring)."""
    from scipy.optimize import least_squares

    s = data.start
    # from the indenter at rest before contact (no force there), or relaxed at the first sample
    s0 = data.approach if data.approach is not None else s
    t, x, F = data.t[s0:], data.x[s0:], data.F[s0:]
    F0 = 0.0 if s0 < s else None
    depth = float(np.max(x))
    free = s0 < s and -float(x[0]) > 1e-6 * depth  # an approach to place the surface in
    on = contact_mask(t, F)
    search = _Search(model, t, x, F, on, F0, (float(x[0]), 0.0) if free else None)
    d, rate = search.indentation(0.0)
    _, xd = derivatives(t, d)
    Ff, Fd = derivatives(t, F)
    contact = on & (np.arange(len(t)) >= s - s0)
    lo, hi = search.theta_bounds()
    start = _start(model, d, xd, F, Ff, Fd, contact)
    best, best_e, refined = None, math.inf, False
    surfaces = [0.0, 0.5 * float(x[0]), float(x[0])] if free else [0.0]
    tries = [(start, c) for c in surfaces] + [(q, 0.0) for q in _lag_starts(model, start, d, F, t)]
    for cand0, c0 in tries:
        cand0 = {n: max(float(cand0[n]), 1e-300) for n in search.names}
        theta0 = np.clip(search.to_theta(cand0, c0), lo + 1e-9, hi - 1e-9)
        try:
            with np.errstate(all="ignore"):
                res = least_squares(lambda th: _safe(search.residual(*search.split(th))), theta0,
                                    bounds=(lo, hi), method="trf", max_nfev=300, x_scale=1.0)
        except (ValueError, FloatingPointError, ZeroDivisionError, OverflowError):
            continue
        cand = search.split(res.x)
        e = search.residual(*cand)
        if np.all(np.isfinite(e)) and float(np.mean(e**2)) < best_e:
            best, best_e, refined = cand, float(np.mean(e**2)), True
    if best is None:
        best = ({n: max(float(start[n]), 1e-300) for n in search.names}, 0.0)
    return _summarize(data, model, *best, search, s0, refined)


def _safe(e: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(e), e, 1e6 * (1.0 + np.abs(np.nan_to_num(e))))


def _summarize(data: Relaxation, model: str, p: dict, c: float, search: _Search, s0: int, refined: bool) -> Fit:
    names = search.names
    rec = search.reconstruction(p, c)
    contact = search.on & (np.arange(len(search.t)) >= data.start - s0)
    e_fit = (search.F - rec)[search.on]
    e = (search.F - rec)[contact]
    n, k = len(e), len(names) + (1 if search.surface else 0)
    rho = _lag1(e_fit)
    n_fit = len(e_fit)
    n_eff = float(min(n, max(1.0, n * (1.0 - rho) / (1.0 + rho))))
    bic = bic_value(e, k, n_eff)
    se, ci, surface_se = _uncertainty(p, c, search, e_fit, n_fit * (1.0 - rho) / (1.0 + rho))
    theta, (lo, hi) = search.to_theta(p, c), search.theta_bounds()
    at_bound = tuple(q for j, q in enumerate(names) if min(theta[j] - lo[j], hi[j] - theta[j]) < AT_BOUND)
    full = np.full(len(data.t), np.nan)
    full[s0:] = rec
    resid = np.full(len(data.t), np.nan)
    resid[s0:][contact] = e
    phases, phase_err = {}, {}
    for ph in PHASES:
        sel = data.phase_mask(ph)[s0:][contact]
        ee = e[sel]
        phase_err[ph] = np.abs(ee)
        phases[ph] = {"samples": int(len(ee)), "mfe_n": float(np.mean(np.abs(ee))) if len(ee) else None,
                      "std_n": float(np.std(ee)) if len(ee) else None}
    return Fit(model=model, parameters={q: float(p[q]) for q in names}, offset_n=data.offset,
               mfe_n=float(np.mean(np.abs(e))), std_n=float(np.std(e)), phases=phases, refined=refined, bic=bic,
               n_eff=n_eff, lag1_autocorrelation=rho, standard_errors=se, ci95=ci, at_bound=at_bound,
               abs_error=np.abs(e), phase_abs_error=phase_err, residual=resid, reconstruction=full,
               surface_m=data.surface_m + c, surface_se_m=surface_se, free_values=k)


def bic_value(e: np.ndarray, k: int, n_eff: float) -> float:
    """n_eff ln(mean e^2) + k ln n_eff: the error penalized by the k fitted values."""
    return n_eff * math.log(max(float(np.mean(e**2)), 1e-300)) + k * math.log(max(n_eff, 1.0))


def _lag1(e: np.ndarray) -> float:
    """Lag-1 autocorrelation of a residual (clipped to [0, 0.999]: negative correlation is not
    credited as extra information)."""
    d = e - np.mean(e)
    den = float(np.dot(d, d))
    if not den > 0:
        return 0.0
    return float(min(0.999, max(0.0, np.dot(d[:-1], d[1:]) / den)))


def _uncertainty(p: dict, c: float, search: _Search, e: np.ndarray, n_eff: float) -> tuple[dict, dict, float]:
    """Standard errors and 95 % intervals from the Jacobian in log-parameters (and the surface)
    by central differences: s^2 (J'J)^-1 inflated by n / n_eff for the residual's
    autocorrelation. Returns (standard errors, intervals, the surface's standard error [m])."""
    names = search.names
    n = len(e)
    n_eff = max(n_eff, 1.0)
    theta = [math.log(p[q]) for q in names] + ([c] if search.surface else [])
    k = len(theta)
    depth = float(np.max(search.x))

    def at(th):
        return search.residual(dict(zip(names, np.exp(th[:len(names)]))), th[len(names)] if search.surface else 0.0)

    J = np.empty((n, k))
    for j in range(k):
        step = 1e-5 if j < len(names) else 1e-5 * depth
        up, dn = np.array(theta, dtype=float), np.array(theta, dtype=float)
        up[j] += step
        dn[j] -= step
        J[:, j] = (at(up) - at(dn)) / (2 * step)
    s2 = float(np.sum(e**2)) / max(n - k, 1)
    unknown = ({q: math.inf for q in names}, {q: (0.0, math.inf) for q in names}, math.inf)
    if not np.all(np.isfinite(J)):
        return unknown
    _, sv, vt = np.linalg.svd(J / np.maximum(np.linalg.norm(J, axis=0), 1e-300), full_matrices=False)
    if sv[-1] <= sv[0] * 1e-10:
        return unknown
    scale = np.maximum(np.linalg.norm(J, axis=0), 1e-300)
    cov = ((vt.T / sv**2) @ vt) / np.outer(scale, scale) * s2 * (n / n_eff)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se = {q: float(p[q] * sd[j]) for j, q in enumerate(names)}
    ci = {q: (float(math.exp(theta[j] - 1.96 * sd[j])), float(math.exp(min(theta[j] + 1.96 * sd[j], 700.0))))
          for j, q in enumerate(names)}
    return se, ci, (float(sd[-1]) if search.surface else 0.0)


def identify(path: str, model: str = "all", progress=None) -> tuple[Relaxation, list[Fit]]:
    """Load a test and fit one model or all of them."""
    data = load_csv(path)
    return data, fit_all(data, model, progress)


def fit_all(data: Relaxation, model: str = "all", progress=None) -> list[Fit]:
    chosen = models() if model == "all" else (model,)
    fits = []
    for k, m in enumerate(chosen, 1):
        if progress:
            progress(f"[{k}/{len(chosen)}] fitting {m}")
        fits.append(fit(data, m))
    return fits
