"""Many tests at once: a table across files and a tissue population for the robustness
analysis (``uncertainty.tissue.population``, docs/spec.md)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..errors import SpecError
from ..physics.laws import MODEL_PARAMETERS
from .data import Relaxation, load_csv
from .fit import Fit, fit_all
from .stats import lowest_error, selected, why_not


@dataclass(frozen=True)
class Study:
    """Every test with its fits, in the order given."""

    tests: list  # of (Relaxation, list[Fit])

    @property
    def models(self) -> list[str]:
        return [f.model for f in self.tests[0][1]]

    def summary(self) -> dict:
        """Per law: parameter medians and ranges over its non-degenerate fits, MFE, and how often
        it had the lowest error, was selected and was degenerate."""
        out = {}
        lowest = Counter(lowest_error(fits).model for _, fits in self.tests)
        chosen = Counter(s.model for s in (selected(fits) for _, fits in self.tests) if s is not None)
        for m in self.models:
            fs = [next(f for f in fits if f.model == m) for _, fits in self.tests]
            good = [f for f in fs if not f.degenerate]
            params = {k: ({"median": float(np.median([f.parameters[k] for f in good])),
                           "min": float(min(f.parameters[k] for f in good)),
                           "max": float(max(f.parameters[k] for f in good))} if good else None)
                      for k in MODEL_PARAMETERS[m]}
            out[m] = {"parameters": params, "mfe_n_median": float(np.median([f.mfe_n for f in fs])),
                      "lowest_error_count": lowest[m], "selected_count": chosen[m],
                      "degenerate_count": sum(f.degenerate for f in fs), "tests": len(fs)}
        return out

    def population_law(self, model: str) -> str:
        """The law of the population: the one asked for, or the one selected on most tests."""
        if model != "all":
            return model
        chosen = Counter(s.model for s in (selected(fits) for _, fits in self.tests) if s is not None)
        if not chosen:
            raise SpecError("<arguments>", "--population", "no test with a fit to design on",
                            "tests on which some law fits without degenerate parameters")
        return max(self.models, key=lambda m: (chosen[m], -self.models.index(m)))

    def population(self, model: str) -> tuple[str, list[dict], list[tuple[str, str]]]:
        """(law, entries, left out): one ``{contact, source, mfe_n, std_n, n_eff, indentation_max_m}``
        entry per test
        whose fit of the law can be designed on; the others with the reason."""
        law = self.population_law(model)
        entries, left = [], []
        for data, fits in self.tests:
            f = next(f for f in fits if f.model == law)
            reason = why_not(f)
            if reason:
                left.append((data.source, reason))
                continue
            entries.append({"contact": {"model": law, **{k: float(f"{v:.6g}") for k, v in f.parameters.items()}},
                            "source": data.source.rsplit("/", 1)[-1], "mfe_n": float(f"{f.mfe_n:.4g}"),
                            "std_n": float(f"{f.std_n:.4g}"), "n_eff": float(f"{f.n_eff:.3g}"),
                            "indentation_max_m": float(f"{float(data.x[data.start:].max()):.6g}")})
        if not entries:
            raise SpecError("<arguments>", "--population", f"no test whose {law} fit can be designed on",
                            "tests on which the law fits without degenerate parameters (" +
                            "; ".join(f"{s}: {r}" for s, r in left) + ")")
        return law, entries, left


def study(paths, model: str = "all", progress=None) -> Study:
    tests = []
    for i, path in enumerate(paths, 1):
        if progress:
            progress(f"[{i}/{len(paths)}] {path}")
        data: Relaxation = load_csv(path)
        fits: list[Fit] = fit_all(data, model)
        tests.append((data, fits))
    return Study(tests)


def table(st: Study) -> str:
    """One row per test (each law's MFE, * degenerate), then one row per law over the tests."""
    models = st.models
    short = {m: m.replace("kelvin_", "k").replace("hunt_crossley", "hc") for m in models}
    lines = [f"{'test':<14} {'contact s':>9} {'depth mm':>8} {'peak N':>7} "
             + " ".join(f"{short[m]:>11}" for m in models) + f"  {'lowest':<10} selected",
             f"{'':<14} {'':>9} {'':>8} {'':>7} " + " ".join(f"{'MFE [N]':>11}" for _ in models)]
    for data, fits in st.tests:
        s = data.start
        sel = selected(fits)
        cells = " ".join(f"{f.mfe_n:>10.4f}{'*' if f.degenerate else ' '}" for f in fits)
        lines.append(f"{data.source.rsplit('/', 1)[-1]:<14} {data.contact_time_s:>9.3g} {data.x[s:].max() * 1e3:>8.3g} "
                     f"{data.F[s:].max():>7.3g} {cells}  {short[lowest_error(fits).model]:<10} "
                     f"{short[sel.model] if sel else '-'}")
    lines.append("* degenerate (a parameter at a search bound): never selected")
    summ = st.summary()
    lines.append("")
    lines.append(f"{'law':<17} {'median MFE':>10} {'lowest':>6} {'selected':>8} {'degenerate':>10}  parameters: "
                 "median [min-max] over non-degenerate fits")
    for m in models:
        e = summ[m]
        ps = ", ".join(f"{k} {v['median']:.3g} [{v['min']:.3g}-{v['max']:.3g}]" if v else f"{k} -"
                       for k, v in e["parameters"].items())
        lines.append(f"{m:<17} {e['mfe_n_median']:>10.4f} {e['lowest_error_count']:>6} {e['selected_count']:>8} "
                     f"{e['degenerate_count']:>10}  {ps}")
    if "qlv" in models:
        by = [{f.model: f for f in fits} for _, fits in st.tests]
        ratios = [b["qlv"].mfe_n / min(b[m].mfe_n for m in ("hunt_crossley", "kelvin_boltzmann") if m in b)
                  for b in by if any(m in b for m in ("hunt_crossley", "kelvin_boltzmann"))]
        if ratios:
            lines.append(f"qlv MFE / the better of hunt_crossley and kelvin_boltzmann: {min(ratios):.2f}-"
                         f"{max(ratios):.2f} (at most 0.7 on {sum(r <= 0.7 for r in ratios)} of {len(ratios)} tests)")
    return "\n".join(lines)
