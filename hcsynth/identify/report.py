"""What ``hcsynth identify`` prints: text, JSON and the spec it can emit."""

from __future__ import annotations

from ..errors import SpecError
from .data import Relaxation
from .fit import Fit
from .stats import kruskal_wallis, lowest_error, selected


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
             f"  {'model':<17} {'parameters':<52} {'MFE [N]':>8} {'STD [N]':>8} {'transient MFE':>13} "
             f"{'transient STD':>13}"]
    for f in fits:
        params = ", ".join(f"{k} = {v:.5g}" for k, v in f.parameters.items())
        lines.append(f"  {f.model:<17} {params:<52} {f.mfe_n:>8.4f} {f.std_n:>8.4f} {f.transient_mfe_n:>13.4f} "
                     f"{f.transient_std_n:>13.4f}")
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
