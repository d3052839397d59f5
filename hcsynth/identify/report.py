"""What ``hcsynth identify`` prints: text, JSON and the spec it can emit."""

from __future__ import annotations

import math

from ..errors import SpecError
from ..physics.equilibrium import EquilibriumError, equilibrium
from ..physics.laws import LAWS, zero_pole
from .data import Relaxation
from .fit import PHASES, Fit
from .stats import ASSUMPTIONS, kruskal_wallis, lowest_error, selected, why_not


def data_dict(data: Relaxation) -> dict:
    """The facts found in a test: contact, offset, noise, phases (times in s)."""
    t = data.t
    phases = {}
    for name, (a, b) in data.phases.items():
        phases[name] = ({"start_s": float(t[a]), "stop_s": float(t[b - 1]), "samples": int(b - a)} if b > a
                        else None)
    return {"source": data.source, "offset_n": data.offset, "noise_std_n": data.noise_std,
            "contact_time_s": data.contact_time_s, "contact_index": int(data.start),
            "surface_position_m": data.surface_m, "indentation_max_m": float(data.x[data.start:].max()),
            "force_max_n": float(data.F[data.start:].max()), "phases": phases, "warnings": list(data.warnings)}


def report(data: Relaxation, fits: list[Fit]) -> dict:
    """The JSON of one test in ``hcsynth identify``: the data's facts, every fit, the comparison."""
    sel = selected(fits)
    out = {"data": data_dict(data), "fits": [f.as_dict() | {"not_selectable": why_not(f)} for f in fits],
           "lowest_error_model": lowest_error(fits).model, "selected_model": sel.model if sel else None,
           "assumptions": ASSUMPTIONS}
    if len(fits) > 1:
        out["kruskal_wallis"] = kruskal_wallis(fits)
    else:  # one law: its keys at the top as well, as format 2 gave them
        out = fits[0].as_dict() | out
    return out


def _phase_text(data: Relaxation) -> str:
    parts = []
    for name, (a, b) in data.phases.items():
        parts.append(f"{name} {data.t[a]:.3g}-{data.t[b - 1]:.3g} s" if b > a else f"no {name}")
    return ", ".join(parts)


def _pct(f: Fit, k: str) -> str:
    se = f.standard_errors[k]
    if not math.isfinite(se):
        return "±?"
    r = 100.0 * se / f.parameters[k]
    return f"±{r:.2g}%" if r < 1000 else "±>1000%"


def text(data: Relaxation, fits: list[Fit]) -> str:
    s = data.start
    contact = (f"contact at t = {data.contact_time_s:.4g} s (force above the {data.offset:.4g} N offset, noise "
               f"{data.noise_std:.2g} N; surface at x = {data.surface_m * 1e3:.4g} mm)" if s > 0
               else "in contact from the first sample (no offset removed)")
    lines = [f"{data.source}: {contact}; {len(data.t) - s} samples: {_phase_text(data)}; deepest "
             f"{data.x[s:].max() * 1e3:.4g} mm, peak {data.F[s:].max():.4g} N"]
    lines += [f"  warning: {w}" for w in data.warnings]
    head = f"  {'model':<17} {'parameters (± standard error)':<66} {'MFE [N]':>8} {'STD [N]':>8}"
    head += "".join(f" {p + ' MFE':>11}" for p in PHASES) + f" {'n_eff':>6}  note"
    lines.append(head)
    for f in fits:
        params = ", ".join(f"{k} = {v:.4g} {_pct(f, k)}" for k, v in f.parameters.items())
        row = f"  {f.model:<17} {params:<66} {f.mfe_n:>8.4f} {f.std_n:>8.4f}"
        row += "".join(f" {f.phases[p]['mfe_n']:>11.4f}" if f.phases[p]["mfe_n"] is not None else f" {'-':>11}"
                       for p in PHASES)
        lines.append(row + f" {f.n_eff:>6.1f}  {why_not(f) or ''}".rstrip())
    if len(fits) > 1:
        kw = kruskal_wallis(fits)
        for window in ("whole",) + PHASES:
            e = kw[window]
            if e["all"] is None:
                continue
            vs = ", ".join(f"{m} {_p(p)}" for m, p in e["against_hunt_crossley"].items())
            thin = "every error" if kw["thinning"] == 1 else f"1 error in {kw['thinning']}"
            lines.append(f"  Kruskal-Wallis p ({window}, {thin}, {e['samples']} each): "
                         f"all {_p(e['all'])}; against hunt_crossley: {vs}")
        sel = selected(fits)
        lines.append(f"  lowest error: {lowest_error(fits).model}; selected for design (lowest BIC among the laws "
                     f"with an equilibrium and no degenerate parameter): {sel.model if sel else 'none'}")
        lines.append(f"  assumptions: {ASSUMPTIONS}")
    return "\n".join(lines)


def _p(p) -> str:
    return "-" if p is None else ("< 1e-300" if p < 1e-300 else f"{p:.3g}")


def design_force(data: Relaxation, f: Fit, force: float | None, field: str = "--force") -> tuple[float, float]:
    """(operating force, the deepest measured indentation) for a spec on ``f``: ``force``, or half
    the static force the fit holds at the deepest measured indentation (so its equilibrium lies
    inside the test); refused when the equilibrium lies beyond the deepest measured indentation."""
    peak = float(data.F[data.start:].max())
    depth = float(data.x[data.start:].max())
    if force is None:
        force = float(f"{0.5 * float(f.contact().rhs(depth, 0.0)):.3g}")
    if not (math.isfinite(force) and force > 0):
        raise SpecError("<arguments>", field, repr(force), "a force [N] > 0")
    try:
        x_s = equilibrium(f.contact(), force)
    except EquilibriumError as e:
        raise SpecError("<arguments>", field, f"{force:g} N", f"a force the {f.model} fit can hold ({e})") from None
    if not x_s <= depth:
        raise SpecError("<arguments>", field, f"{force:g} N (x_s = {x_s * 1e3:.4g} mm on the {f.model} fit)",
                        f"a force whose equilibrium lies within the measured indentation ({depth * 1e3:.4g} mm; "
                        f"the test peaked at {peak:.4g} N)")
    return force, depth


def choose(fits: list[Fit], model: str) -> Fit:
    """The fit a spec is written for: the one law asked for, or the selected one; refused when it
    cannot be designed on (no equilibrium, degenerate)."""
    chosen = fits[0] if model != "all" else selected(fits)
    if chosen is None:
        reasons = "; ".join(f"{f.model}: {why_not(f)}" for f in fits)
        raise SpecError("<arguments>", "--emit-spec", "no fit to design on", f"a non-degenerate fit ({reasons})")
    reason = why_not(chosen)
    if reason:
        raise SpecError("<arguments>", "--emit-spec", f"a {chosen.model} fit ({reason})",
                        "a law that can be designed on: choose another --model")
    return chosen


PAPER_R = 0.005  # N^2: the paper's measurement noise variance, where a test measures none


def measured_r(noise_std: float | None) -> float:
    """observer.R from a test: the variance of the force noise before contact [N^2] (4
    significant digits), or the paper's PAPER_R when the test has no samples before contact."""
    return float(f"{noise_std ** 2:.4g}") if noise_std else PAPER_R


def spec_for(f: Fit, name: str | None = None, force: float = 5.0, indentation_max: float | None = None,
             noise_std: float | None = None) -> dict:
    """A spec designing on the fitted law at ``force``, simulated against it: poles -5, -5 (and
    for a lag law the third on its zero -K/eta, within -0.01 to -25 rad/s); observer.R from the
    measured noise (:func:`measured_r`). Numbers are written with 6 significant digits."""
    if not LAWS[f.model].designable:
        raise SpecError("<arguments>", "--emit-spec", f"a {f.model} fit",
                        "a model that can be designed on (maxwell has no static stiffness): choose --model")
    contact = {"model": f.model, **{k: float(f"{v:.6g}") for k, v in f.parameters.items()}}
    poles = [-5.0, -5.0] + ([zero_pole(f.contact())] if LAWS[f.model].lag else [])
    op = {"force": float(f"{force:.6g}")}
    if indentation_max is not None:
        op["indentation_max"] = float(f"{indentation_max:.6g}")
    return {
        "name": name or f"identified_{f.model}",
        "sample_time": 0.001,
        "robot": {"velocity_damping": 0.05},
        "contact": contact,
        "operating_point": op,
        "design": {"poles": poles},
        "observer": {"Qx": 1.0e-6, "Qp": 1.0e-2, "R": measured_r(noise_std)},
        "limits": {"u_max": 50.0, "force_max": float(f"{3 * force:.6g}")},
        "simulation": {"tissue": dict(contact), "duration": 6.0,
                       "reference": {"initial": float(f"{0.1 * force:.6g}"), "final": op["force"], "step_time": 0.5}},
    }
