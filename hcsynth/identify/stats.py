"""Comparing fits: Kruskal-Wallis tests of the errors (the paper's Tables 4-5), the lowest
error, and the selection by BIC."""

from __future__ import annotations

from .fit import Fit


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
