"""Contact-model identification from relaxation tests (method.md sec. 8, the paper's Sec. 3).

Data: columns ``t,x,F`` [s, m, N], uneven sampling allowed. A force offset before
contact is estimated (median force before the indentation starts) and removed.

- Linear laws (elastic, Kelvin-Voigt, Maxwell, Kelvin-Boltzmann): least squares on
  moving-average-filtered derivatives, constrained to positive parameters
  (non-negative least squares); the laws with dF/dt are then refined on the force
  *reconstructed from x alone* (the ODE integrated exactly for piecewise-linear x),
  kept if that lowers its error.
- Hunt-Crossley: Levenberg-Marquardt on log-parameters (so K, lambda, beta > 0).

Reconstruction errors over the contact (MFE = mean |F - F_rec|, STD of F - F_rec)
for the whole test and its transient (first 0.8 s of contact), and Kruskal-Wallis
tests of the absolute errors (Tables 3-5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SpecError
from .spec import MODEL_PARAMETERS, Contact

MODELS = tuple(MODEL_PARAMETERS)  # elastic, maxwell, kelvin_voigt, kelvin_boltzmann, hunt_crossley
TRANSIENT_S = 0.8
MIN_SAMPLES = 40
FILTER_S = 0.01  # moving-average window [s] (at least 3 samples)


@dataclass(frozen=True)
class Relaxation:
    t: np.ndarray
    x: np.ndarray
    F: np.ndarray  # offset removed
    offset: float
    start: int  # first sample in contact
    source: str


def load_csv(path: str) -> Relaxation:
    """Read and check a relaxation test; bad data raises SpecError naming what and where."""
    src = str(path)
    try:
        with open(src, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        raise SpecError(src, "<file>", "no such file", "a CSV file with columns t,x,F") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(src, "<file>", f"unreadable ({e.__class__.__name__})", "a UTF-8 CSV file") from None
    lines = [ln for ln in lines if ln.strip()]
    if not lines:
        raise SpecError(src, "<file>", "an empty file", "a header row t,x,F and samples")
    head = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in ("t", "x", "F") if c not in head]
    if missing:
        raise SpecError(src, "header", f"columns {head}", f"a header naming t, x and F (missing {', '.join(missing)})")
    idx = [head.index(c) for c in ("t", "x", "F")]
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(head):
            raise SpecError(src, f"line {n}", f"{len(cells)} cells", f"{len(head)} cells, as in the header")
        try:
            vals = [float(cells[i]) for i in idx]
        except ValueError:
            bad = next(cells[i] for i in idx if not _isfloat(cells[i]))
            raise SpecError(src, f"line {n}", f"a non-numeric cell {bad.strip()!r}", "numbers") from None
        if not all(math.isfinite(v) for v in vals):
            raise SpecError(src, f"line {n}", "NaN or infinity", "finite numbers")
        rows.append(vals)
    if len(rows) < MIN_SAMPLES:
        raise SpecError(src, "<samples>", f"{len(rows)} samples", f"at least {MIN_SAMPLES}")
    a = np.array(rows)
    t, x, F = a[:, 0], a[:, 1], a[:, 2]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.nonzero(dt <= 0)[0][0])
        raise SpecError(src, f"line {k + 3}", f"t = {t[k + 1]!r} after {t[k]!r}", "strictly increasing time")
    xmax = float(np.max(x))
    if not xmax > 0:
        raise SpecError(src, "x", "no positive indentation", "a test that indents the tissue (x > 0)")
    inside = np.nonzero(x > 1e-3 * xmax)[0]
    start = int(inside[0])
    offset = float(np.median(F[:start])) if start > 0 else 0.0
    Fc = F - offset
    if not np.max(Fc[start:]) > 0:
        raise SpecError(src, "F", "no force above the offset while indenting", "a test with contact")
    if len(t) - start < MIN_SAMPLES:
        raise SpecError(src, "<samples>", f"{len(t) - start} samples in contact", f"at least {MIN_SAMPLES}")
    return Relaxation(t=t, x=x, F=Fc, offset=offset, start=start, source=src)


def _isfloat(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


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
    if model == "elastic":
        return p["K"] * x
    if model == "kelvin_voigt":
        return p["K"] * x + p["b"] * xd_f
    if model == "hunt_crossley":
        xb = np.power(np.maximum(x, 0.0), p["beta"])
        return p["K"] * xb + p["lambda"] * xb * xd_f
    if model == "kelvin_boltzmann":
        return simulate_lag(t, x, p["K"] * x[0], p["K"], p["eta"], p["gamma"])
    if model == "maxwell":
        return simulate_lag(t, x, F0, 0.0, p["b"], p["alpha"])
    raise ValueError(model)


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
    xf, xd = derivatives(t, x)
    Ff, Fd = derivatives(t, F)
    on = contact_mask(F)
    tiny = 1e-12
    if model == "elastic":
        p = dict(zip(("K",), _nnls(x[on, None], F[on])))
    elif model == "kelvin_voigt":
        p = dict(zip(("K", "b"), _nnls(np.column_stack([x, xd])[on], F[on])))
    elif model == "maxwell":  # F = b xd - alpha F'
        b, alpha = _nnls(np.column_stack([xd, -Fd])[on], Ff[on])
        p = {"b": b, "alpha": alpha}
    elif model == "kelvin_boltzmann":  # F = K x + eta xd - gamma F'
        K, eta, gamma = _nnls(np.column_stack([x, xd, -Fd])[on], Ff[on])
        p = {"K": K, "eta": eta, "gamma": gamma}
    elif model == "hunt_crossley":
        p = _fit_hunt_crossley(x[on], xd[on], F[on])
    else:
        raise ValueError(model)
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
        xb = xp**beta
        K, lam = _nnls(np.column_stack([xb, xb * xd]), F)
        r = float(np.sum((K * xb + lam * xb * xd - F) ** 2))
        if best is None or r < best[0]:
            best = (r, K, lam, beta)
    _, K, lam, beta = best
    lam = max(lam, 1e-9 * K)
    theta0 = np.log([K, lam, beta])

    def resid(th):
        k, la, be = np.exp(th)
        xb = xp**be
        return k * xb + la * xb * xd - F

    with np.errstate(all="ignore"):
        res = least_squares(resid, theta0, method="lm", max_nfev=2000)
    K, lam, beta = np.exp(res.x)
    return {"K": K, "lambda": lam, "beta": beta}


def kruskal_wallis(fits: list[Fit]) -> dict:
    """p-values of the models' absolute errors: all together, and each against HC (Tables 4-5).

    As in the paper, Maxwell (no static force) is left out of the comparison.
    """
    from scipy.stats import kruskal

    out = {}
    for window, attr in (("whole", "abs_error"), ("transient", "transient_abs_error")):
        cand = [f for f in fits if f.model != "maxwell"]
        entry = {"models": [f.model for f in cand]}
        entry["all"] = float(kruskal(*[getattr(f, attr) for f in cand]).pvalue) if len(cand) >= 2 else None
        hc = next((f for f in cand if f.model == "hunt_crossley"), None)
        entry["against_hunt_crossley"] = (
            {f.model: float(kruskal(getattr(hc, attr), getattr(f, attr)).pvalue) for f in cand if f is not hc}
            if hc is not None else {})
        out[window] = entry
    return out


def lowest_error(fits: list[Fit]) -> Fit:
    return min(fits, key=lambda f: f.mfe_n)


def selected(fits: list[Fit]) -> Fit:
    """The model the data support best: lowest BIC (a nested model that fits no better loses)."""
    return min(fits, key=lambda f: f.bic)


# ---------------------------------------------------------------------------------
# synthetic tests


def relaxation_protocol(contact: Contact, sample_time: float = 1e-3, depth: float = 0.015,
                        initial_force: float = 0.5):
    """Indentation of the paper's protocol (method.md sec. 8): from the initial-force contact,
    ramp by ``depth`` in 0.5 s, hold 20 s, ramp back to the start in 1 s (0.1 s at rest first).
    Maxwell has no static force: it starts at x = 0.
    """
    from .contact import equilibrium, law

    x0 = 0.0 if contact.model == "maxwell" else equilibrium(law(contact), initial_force)
    t = np.arange(0.0, 0.1 + 0.5 + 20.0 + 1.0 + 1e-12, sample_time)
    x = np.interp(t, [0.0, 0.1, 0.6, 20.6, 21.6], [x0, x0, x0 + depth, x0 + depth, x0])
    return t, x


def synthetic_test(contact: Contact, noise_std: float = 0.0, seed: int = 0, sample_time: float = 1e-3):
    """(t, x, F) of the protocol on ``contact``; F never negative, plus Gaussian noise."""
    t, x = relaxation_protocol(contact, sample_time)
    p = contact.params
    if contact.model in ("kelvin_boltzmann", "maxwell"):
        K = p["K"] if contact.model == "kelvin_boltzmann" else 0.0
        eta = p["eta"] if contact.model == "kelvin_boltzmann" else p["b"]
        lag = p["gamma"] if contact.model == "kelvin_boltzmann" else p["alpha"]
        F = simulate_lag(t, x, K * x[0], K, eta, lag)
    else:
        from .contact import law

        v = np.gradient(x, t)  # the rate of each linear piece (its mean at the kinks)
        rhs = law(contact).rhs.map(len(t))
        F = np.array(rhs(x[None, :], v[None, :])).ravel()
    F = np.maximum(F, 0.0)
    rng = np.random.default_rng(seed)
    if noise_std > 0:
        F = F + noise_std * rng.standard_normal(len(F))
    return t, x, F


def csv_text(t, x, F) -> str:
    rows = ["t,x,F"] + [f"{a:.6f},{b:.9e},{c:.9g}" for a, b, c in zip(t, x, F)]
    return "\n".join(rows) + "\n"


def identify(path: str, model: str = "all", progress=None) -> tuple[Relaxation, list[Fit]]:
    """Load a test and fit one model or all of them."""
    data = load_csv(path)
    models = MODELS if model == "all" else (model,)
    fits = []
    for k, m in enumerate(models, 1):
        if progress:
            progress(f"[{k}/{len(models)}] fitting {m}")
        fits.append(fit(data, m))
    return data, fits


def report(data: Relaxation, fits: list[Fit]) -> dict:
    """The JSON of ``hcsynth identify``: one fit's keys, or ``fits`` and ``kruskal_wallis``."""
    if len(fits) == 1:
        return fits[0].as_dict()
    return {"fits": [f.as_dict() for f in fits], "kruskal_wallis": kruskal_wallis(fits),
            "lowest_error_model": lowest_error(fits).model, "selected_model": selected(fits).model,
            "offset_n": data.offset}


def text(data: Relaxation, fits: list[Fit]) -> str:
    s = data.start
    lines = [f"{data.source}: force offset {data.offset:.4g} N removed; {len(data.t) - s} samples in contact "
             f"({data.t[s]:.3g}-{data.t[-1]:.3g} s)",
             f"  {'model':<17} {'parameters':<52} {'MFE [N]':>8} {'STD [N]':>8} {'transient MFE':>13}"]
    for f in fits:
        params = ", ".join(f"{k} = {v:.5g}" for k, v in f.parameters.items())
        lines.append(f"  {f.model:<17} {params:<52} {f.mfe_n:>8.4f} {f.std_n:>8.4f} {f.transient_mfe_n:>13.4f}")
    if len(fits) > 1:
        kw = kruskal_wallis(fits)
        for window in ("whole", "transient"):
            e = kw[window]
            vs = ", ".join(f"{m} {_p(p)}" for m, p in e["against_hunt_crossley"].items())
            lines.append(f"  Kruskal-Wallis p ({window}{' 0-0.8 s' if window == 'transient' else ' test'}): "
                         f"all {_p(e['all'])}; against hunt_crossley: {vs}")
        lines.append(f"  lowest error: {lowest_error(fits).model}; selected (BIC, parameters penalized): "
                     f"{selected(fits).model}")
    return "\n".join(lines)


def _p(p) -> str:
    return "-" if p is None else ("< 1e-300" if p < 1e-300 else f"{p:.3g}")


def spec_for(f: Fit, name: str | None = None, force: float = 5.0) -> dict:
    """A spec designing on the fitted law, simulated against it (the paper's case otherwise)."""
    if f.model == "maxwell":
        raise SpecError("<arguments>", "--emit-spec", "a maxwell fit",
                        "a model that can be designed on (maxwell has no static stiffness): choose --model")
    contact = {"model": f.model, **{k: float(f"{v:.6g}") for k, v in f.parameters.items()}}
    poles = [-5.0, -5.0, -25.0] if f.model == "kelvin_boltzmann" else [-5.0, -5.0]
    return {
        "name": name or f"identified_{f.model}",
        "sample_time": 0.001,
        "robot": {"velocity_damping": 0.05},
        "contact": contact,
        "operating_point": {"force": force},
        "design": {"poles": poles},
        "observer": {"Qx": 1.0e-6, "Qp": 1.0e-2, "R": 0.005},
        "limits": {"u_max": 50.0, "force_max": 3 * force},
        "simulation": {"tissue": dict(contact), "duration": 6.0,
                       "reference": {"initial": 0.1 * force, "final": force, "step_time": 0.5}},
    }
