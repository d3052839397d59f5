"""Comparing fits: Kruskal-Wallis tests of the errors (the paper's Tables 4-5), the lowest
error, and the selection by BIC, with the residuals' autocorrelation accounted for."""

from __future__ import annotations

import math

from ..physics.laws import LAWS
from .fit import PHASES, Fit, bic_value

ASSUMPTIONS = ("p-values and BIC use the effective sample size n_eff of the residual (AR(1) lag-1 "
               "autocorrelation): Kruskal-Wallis runs on every m-th error, m = n / n_eff of the best fit, and "
               "still assumes those thinned errors independent; intervals from the Jacobian assume a correct law "
               "with stationary noise")


def common_n_eff(fits: list[Fit]) -> float:
    """The effective sample size used to compare laws: that of the lowest-error fit (its
    residual is closest to the noise)."""
    return lowest_error(fits).n_eff


def thinning(fits: list[Fit]) -> int:
    n = len(lowest_error(fits).abs_error)
    return max(1, int(math.ceil(n / max(common_n_eff(fits), 1.0))))


def kruskal_wallis(fits: list[Fit]) -> dict:
    """p-values of the laws' absolute errors on the thinned residuals: all together, and each
    against HC, over the whole contact and per phase (Tables 4-5).

    As in the paper, Maxwell (no static force) is left out of the comparison.
    """
    from scipy.stats import kruskal

    m = thinning(fits)
    out = {"thinning": m}
    cand = [f for f in fits if LAWS[f.model].designable]
    for window in ("whole",) + PHASES:
        errs = {f.model: (f.abs_error if window == "whole" else f.phase_abs_error[window])[::m] for f in cand}
        usable = len(cand) >= 2 and all(len(v) >= 5 for v in errs.values())
        entry = {"models": [f.model for f in cand], "samples": int(len(next(iter(errs.values())))) if errs else 0}
        entry["all"] = float(kruskal(*errs.values()).pvalue) if usable else None
        hc = errs.get("hunt_crossley")
        entry["against_hunt_crossley"] = ({k: float(kruskal(hc, v).pvalue) for k, v in errs.items()
                                           if k != "hunt_crossley"} if usable and hc is not None else {})
        out[window] = entry
    return out


def lowest_error(fits: list[Fit]) -> Fit:
    return min(fits, key=lambda f: f.mfe_n)


def bic(f: Fit, n_eff: float) -> float:
    """The fit's BIC at another effective sample size (fit.bic_value)."""
    return bic_value(f.abs_error, f.free_values, n_eff)


def candidates(fits: list[Fit]) -> list[Fit]:
    """The fits a spec may be designed on: a law with a static equilibrium, not degenerate."""
    return [f for f in fits if LAWS[f.model].designable and not f.degenerate]


def selected(fits: list[Fit]) -> Fit | None:
    """The law the data support best among the candidates: lowest BIC at the common effective
    sample size (a nested law that fits no better loses); None when no fit is a candidate."""
    cand = candidates(fits)
    if not cand:
        return None
    n = common_n_eff(fits)
    return min(cand, key=lambda f: bic(f, n))


def why_not(f: Fit) -> str | None:
    """Why a fit cannot be selected (None when it can)."""
    if not LAWS[f.model].designable:
        return "no static equilibrium"
    if f.at_bound:
        return f"degenerate: {', '.join(f.at_bound)} at a search bound"
    if f.degenerate:
        return "degenerate: parameters not identifiable"
    return None
