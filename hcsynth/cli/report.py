"""What the commands print: the JSON of docs/api.md and the human summaries."""

from __future__ import annotations

import math

import numpy as np

from ..numerics import finite_or_none
from ..sim.metrics import HOLD_AFTER_S


def _rows(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def nominal_margins(d, disk_skew: float = 0.0):
    """The design's margins, their disk margin of skew ``disk_skew`` (the balanced one by default)."""
    if disk_skew == 0.0:
        return d.margins
    import dataclasses

    from ..control.margins import loop_margins

    return dataclasses.replace(d.margins, disk=loop_margins(d.loop(), sigma=disk_skew).disk)


def design_json(d, disk_skew: float = 0.0) -> dict:
    """``hcsynth design --json`` (docs/api.md: order, linearization, A..Gamma, L, Lr, ...)."""
    lin = d.linearization
    mg = nominal_margins(d, disk_skew)
    return {
        "name": d.spec.name,
        "model": d.spec.contact.model,
        "order": d.order,
        "sample_time": d.sample_time,
        "sample_time_s": d.sample_time,
        # every law (the unit-free keys of the contract kept beside the ones with units)
        "linearization": {"x_s": lin.x_s, "K_tilde": lin.K_tilde, "lambda_tilde": lin.lambda_tilde,
                          "offset": lin.offset, "x_s_m": lin.x_s, "K_tilde_n_per_m": lin.K_tilde,
                          "lambda_tilde_n_s_per_m": lin.lambda_tilde, "offset_n": lin.offset, "lag_s": lin.lag},
        "A": _rows(d.plant.A), "B": _rows(d.plant.B), "C": _rows(d.plant.C),
        "Phi": _rows(d.discrete.Phi), "Gamma": _rows(d.discrete.Gamma),
        "L": _rows(d.L), "Lr": d.Lr,
        "kalman_gain": _rows(d.kalman_gain),
        "margins": margins_json(mg),
        "closed_loop_poles": [[p.real, p.imag] for p in d.closed_loop_poles],
        "closed_loop_poles_rad_s": [[p.real, p.imag] for p in d.closed_loop_poles],
        "requested_poles": [[p.real, p.imag] for p in d.poles_s],
        "requested_poles_rad_s": [[p.real, p.imag] for p in d.poles_s],
        "delay_samples": d.delay,
        "true_delay_samples": d.true_delay,
        "true_loop_margins": margins_json(d.margins_with_delay(d.true_delay)) if d.true_delay != d.delay else None,
        "delay_mismatch_margins": {str(k): margins_json(d.margins_with_delay(k)) for k in _mismatch(d)},
        "schedule": schedule_json(d) if d.scheduled else None,
        "reference_filter": reference_filter_json(d),
        "motion": ({"tones_hz": list(d.spec.motion.tones_hz), "resonator_q": list(d.spec.motion.tone_weights)}
                   if d.tones else None),
    }


def reference_filter_json(d) -> dict | None:
    """design.reference_filter: its gain c, its pole (z and the continuous equivalent) and the
    tissue zero it cancels; None without a filter."""
    if not d.reference_filter:
        return None
    c = d.reference_filter[0]
    lin = d.linearization
    return {"kind": d.spec.reference_filter, "gain": c, "pole_z": 1.0 - c,
            "pole_rad_s": float(np.log1p(-c) / d.sample_time),
            "tissue_zero_rad_s": -lin.K_tilde / lin.lambda_tilde}


def _mismatch(d) -> list[int]:
    """The true delays one sample off the designed one (a delay-aware design only)."""
    return [k for k in (d.delay - 1, d.delay + 1) if k >= 0] if d.delay else []


def verify_json(name: str, results) -> dict:
    """``hcsynth verify --json`` (docs/api.md): every comparison of the compiled targets with the
    reference (the modes too, with a life cycle)."""
    return {"name": name, "ok": all(c.ok for c in results),
            "comparisons": [{"target": c.target, "precision": c.precision, "case": c.case, "steps": c.steps,
                             "max_abs_diff": c.max_abs_diff, "max_rel_diff": c.max_rel_diff,
                             "active_state_rel_diff": c.active_state_rel_diff, "tolerance": c.tolerance,
                             "faults_equal": c.faults_equal, "modes_equal": c.modes_equal, "all_finite": c.all_finite,
                             "ok": c.ok} for c in results]}


def margins_json(mg) -> dict:
    """Every margin (docs/api.md); infinite or absent values are null. An unstable loop has
    ``stable`` false, its ``spectral_radius`` and null margins."""
    return {"stable": bool(mg.stable), "spectral_radius": float(mg.spectral_radius),
            "gain_margin_db": finite_or_none(mg.gain_margin_db), "phase_margin_deg": finite_or_none(mg.phase_margin_deg),
            "gain_crossover_rad_s": finite_or_none(mg.gain_crossover_rad_s),
            "phase_crossover_rad_s": finite_or_none(mg.phase_crossover_rad_s),
            "gain_margin_low_db": finite_or_none(mg.gain_margin_low_db), "gain_margin_low_rad_s": finite_or_none(mg.gain_margin_low_rad_s),
            "gain_interval": [finite_or_none(mg.gain_interval[0]), finite_or_none(mg.gain_interval[1])] if mg.stable else None,
            "stable_gain_intervals": [[finite_or_none(a), finite_or_none(b)] for a, b in mg.gain_intervals],
            "delay_margin_s": finite_or_none(mg.delay_margin_s), "delay_margin_samples": finite_or_none(mg.delay_margin_samples),
            "delay_margin_rad_s": finite_or_none(mg.delay_margin_rad_s),
            "delay_margin_int_samples": (None if not mg.stable else
                                         "inf" if mg.delay_margin_int == math.inf else int(mg.delay_margin_int)),
            "delay_margin_int_is_lower_bound": bool(mg.delay_margin_int_bounded),
            "modulus_margin": finite_or_none(mg.modulus_margin), "modulus_margin_rad_s": finite_or_none(mg.modulus_margin_rad_s),
            "disk": None if mg.disk is None else {
                "alpha": finite_or_none(mg.disk.alpha), "sigma": mg.disk.sigma,
                "gain": [finite_or_none(mg.disk.gain[0]), finite_or_none(mg.disk.gain[1])],
                "phase_deg": finite_or_none(mg.disk.phase_deg), "rad_s": finite_or_none(mg.disk.rad_s)},
            "gain_crossovers_rad_s": [finite_or_none(x) for x in mg.gain_crossovers_rad_s],
            "phase_crossovers_rad_s": [finite_or_none(x) for x in mg.phase_crossovers_rad_s],
            **{k: finite_or_none(v) for k, v in mg.extra.items()}}


def _intervals(mg) -> str:
    return ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in mg.gain_intervals) or "none found"


def _delay_int(mg) -> str:
    if mg.delay_margin_int == math.inf:
        return "any number of"
    return f"{'at least ' if mg.delay_margin_int_bounded else ''}{int(mg.delay_margin_int)}"


def margins_text(mg) -> list[str]:
    """The margins as the design summary prints them (three lines; one for an unstable loop)."""
    if not mg.stable:
        return [f"  margins         UNSTABLE: a closed-loop pole at |z| = {mg.spectral_radius:.6g} (spectral radius); "
                f"no margin. Stable loop gains: x {_intervals(mg)}"]
    wgc = "-" if mg.gain_crossover_rad_s is None else f"{mg.gain_crossover_rad_s:.4g} rad/s"
    wpc = "-" if mg.phase_crossover_rad_s is None else f"{mg.phase_crossover_rad_s:.4g} rad/s"
    low = ("none" if mg.gain_margin_low_db is None else
           f"{mg.gain_margin_low_db:.2f} dB" + ("" if mg.gain_margin_low_rad_s is None else
                                                f" (at {mg.gain_margin_low_rad_s:.4g} rad/s)"))
    k_low, k_high = mg.gain_interval
    delay = ("inf" if not math.isfinite(mg.delay_margin_s) else
             f"{mg.delay_margin_s * 1e3:.4g} ms = {mg.delay_margin_samples:.2f} samples")
    lines = [f"  margins         GM = {_margin(mg.gain_margin_db, 'dB')} (at {wpc}), "
             f"PM = {_margin(mg.phase_margin_deg, 'deg')} (at {wgc}); spectral radius {mg.spectral_radius:.6g}",
             f"                  lower GM = {low}; stable for loop gain x [{k_low:.4g}, {k_high:.4g}]"]
    if len(mg.gain_intervals) > 1:
        lines.append(f"                  stable loop gains form {len(mg.gain_intervals)} intervals: x {_intervals(mg)}")
    lines.append(f"                  delay margin {delay} ({_delay_int(mg)} whole extra samples stay stable); "
                 f"modulus margin {mg.modulus_margin:.3f} (at {mg.modulus_margin_rad_s:.4g} rad/s)")
    if mg.disk is not None:
        k = mg.disk
        top = "inf" if not math.isfinite(k.gain[1]) else f"{k.gain[1]:.4g}"
        lines.append(f"                  disk margin alpha = {k.alpha:.4g} (skew {k.sigma:g}): gain x [{k.gain[0]:.4g}, "
                     f"{top}] with phase +-{k.phase_deg:.2f} deg at once (at {k.rad_s:.4g} rad/s)")
    lines.extend(_figure_lines(mg))
    return lines


def _figure_lines(mg) -> list[str]:
    """The registered margin figures (control.margins.FIGURES), one line each."""
    from ..control.margins import FIGURES

    def value(v: float, unit: str) -> str:
        return "undefined" if math.isnan(v) else "inf" if math.isinf(v) else f"{v:.4g}" + ("" if unit == "-" else f" {unit}")

    return [f"                  {FIGURES[k].label} {value(v, FIGURES[k].unit)}" for k, v in mg.extra.items()
            if k in FIGURES]


def margins_brief(mg) -> str:
    """One line: GM, PM and the delay margins, or UNSTABLE with the spectral radius."""
    if not mg.stable:
        return f"UNSTABLE (spectral radius {mg.spectral_radius:.6g})"
    return (f"GM = {_margin(mg.gain_margin_db, 'dB')}, PM = {_margin(mg.phase_margin_deg, 'deg')}, delay margin "
            f"{mg.delay_margin_samples:.2f} samples ({_delay_int(mg)} whole extra samples stay stable)")


def _vec(a, fmt: str = "{:.6g}") -> str:
    return "[" + ", ".join(fmt.format(v) for v in np.ravel(a)) + "]"


def _complex(p: complex) -> str:
    if abs(p.imag) < 1e-9 * max(1.0, abs(p.real)):
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{p.imag:+.4g}j"


def _margin(v, unit: str) -> str:
    return "inf" if not math.isfinite(v) else f"{v:.2f} {unit}"


def design_text(d, disk_skew: float = 0.0) -> str:
    s = d.spec
    lin = d.linearization
    mg = nominal_margins(d, disk_skew)
    lines = [f"{s.name}: {s.contact.model} design at F_d = {s.force:g} N, Ts = {s.sample_time * 1e3:g} ms, "
             f"Kv = {s.velocity_damping:g} 1/s ({s.source})"]
    lines.append(f"  linearization   x_s = {lin.x_s * 1e3:.6g} mm, K_tilde = {lin.K_tilde:.6g} N/m, "
                 f"lambda_tilde = {lin.lambda_tilde:.6g} N s/m, offset = {lin.offset:.6g} N")
    num = " ".join(f"{c:+.6g}" for c in d.plant.num)
    den = " ".join(f"{c:+.6g}" for c in d.plant.den)
    lines.append(f"  plant G(s)      num [{num}] / den [{den}]  (order {d.plant.order}"
                 + (f", and {d.delay} delay-buffer states)" if d.delay else ")"))
    lines.append(f"  poles           s = {', '.join(_complex(p) for p in d.poles_s)} rad/s")
    lines.append(f"  feedback        L = {_vec(d.L)}, Lr = {d.Lr:.6g}")
    lines.append(f"  observer        Qx = {s.observer.Qx:g}, Qp = {s.observer.Qp:g}, R = {s.observer.R:g}, "
                 f"gain = {s.observer.gain}; steady-state K = {_vec(d.kalman_gain)}")
    if d.tones:
        lines.append(f"  motion model    resonators at {', '.join(f'{f:.4g}' for f in s.motion.tones_hz)} Hz "
                     f"(Q = {', '.join(f'{q:.3g}' for q in s.motion.tone_weights)}): the active observer cancels "
                     f"that motion")
    lines.extend(margins_text(mg))
    lines.append(f"  closed loop     {', '.join(_complex(p) for p in d.closed_loop_poles)} rad/s")
    if d.delay or d.true_delay:
        lines.append(f"  delay           designed for {d.delay} samples of loop delay; the simulation's true delay: "
                     f"{d.true_delay} samples")
    if d.true_delay != d.delay:
        lines.append(f"  with the true delay of {d.true_delay} samples:")
        lines.extend(margins_text(d.margins_with_delay(d.true_delay)))
    for k in _mismatch(d):
        mg_k = d.margins_with_delay(k)
        lines.append(f"  true delay {k} (designed for {d.delay}): {margins_brief(mg_k)}")
    rf = reference_filter_json(d)
    if rf is not None:
        lines.append(f"  reference filter rf = rf + c (r - rf), c = {rf['gain']:.6g}: pole s = {rf['pole_rad_s']:.6g} "
                     f"rad/s on the plant zero -K_tilde/lambda_tilde = {rf['tissue_zero_rad_s']:.6g} rad/s"
                     + (" (here; scheduled on r)" if d.scheduled else ""))
    if d.scheduled:
        lines.extend(schedule_text(d))
    return "\n".join(lines)


def schedule_text(d) -> list[str]:
    """The grid's designs and the frozen-point margins between them."""
    sj = schedule_json(d)
    on = "the force estimate xa0" if d.spec.schedule_on == "estimate" else "the reference r"
    lines = [f"  schedule        {len(d.schedule)} designs, interpolated on {on}; margins with the true delay of "
             f"{sj['frozen']['delay_samples']} samples",
             f"  {'F [N]':>8} {'x_s [mm]':>9} {'K_tilde':>10} {'lambda_t':>10}  {'L':<34} {'Lr':>9} {'GM [dB]':>8} "
             f"{'PM [deg]':>8} {'delay m.':>8}"]
    for g in sj["points"]:
        lin, m = g["linearization"], g["margins"]
        lines.append(f"  {g['force_n']:>8g} {lin['x_s_m'] * 1e3:>9.4g} {lin['K_tilde_n_per_m']:>10.4g} "
                     f"{lin['lambda_tilde_n_s_per_m']:>10.4g}  {_vec(g['L'], '{:.4g}'):<34} {g['Lr']:>9.4g} "
                     f"{_fm(m['gain_margin_db'])} {_fm(m['phase_margin_deg'])} {_fm(m['delay_margin_samples'])}")
    fz = sj["frozen"]
    unstable = [p["force_n"] for p in fz["points"] if not p["stable"]]
    if unstable:
        lines.append(f"  frozen points   UNSTABLE at {len(unstable)} of {len(fz['points'])} forces ("
                     f"{', '.join(f'{f:.4g}' for f in unstable)} N)")
    else:
        lines.append(f"  frozen points   {len(fz['points'])} forces from {fz['points'][0]['force_n']:g} to "
                     f"{fz['points'][-1]['force_n']:g} N: worst PM {fz['worst_phase_margin']['phase_margin_deg']:.2f} "
                     f"deg at {fz['worst_phase_margin']['force_n']:.4g} N, worst GM "
                     f"{fz['worst_gain_margin']['gain_margin_db']:.2f} dB at {fz['worst_gain_margin']['force_n']:.4g} N")
    if d.reference_filter:
        poles = ", ".join(f"{g['reference_filter']['pole_rad_s']:.4g}" for g in sj["points"])
        lines.append(f"  reference filter on r (outside the loop): pole s = {poles} rad/s at the grid's forces")
    return lines


def _fm(v) -> str:
    return f"{'-':>8}" if v is None else f"{v:>8.2f}"


def schedule_json(d) -> dict:
    """``design --json`` ``schedule``: every grid design (linearization, gains, margins with the
    true delay) and the frozen-point margins between them (docs/api.md)."""
    from ..analysis.schedule import coarse_intervals, frozen_points

    delay = d.true_delay
    pts = frozen_points(d)
    at_grid = [p for p in pts if p.on_grid]  # the frozen controller at a grid force is that force's design
    grid = []
    for g, here in zip(d.schedule, at_grid):
        lin = g.linearization
        grid.append({"force_n": g.spec.force,
                     "linearization": {"x_s_m": lin.x_s, "K_tilde_n_per_m": lin.K_tilde,
                                       "lambda_tilde_n_s_per_m": lin.lambda_tilde, "offset_n": lin.offset,
                                       "lag_s": lin.lag},
                     "L": [float(v) for v in np.ravel(g.L)], "Lr": g.Lr,
                     "kalman_gain": [float(v) for v in np.ravel(g.kalman_gain)],
                     "margins": margins_json(here.margins),
                     "reference_filter": reference_filter_json(g)})
    from ..control.margins import rank

    frozen = [{"force_n": p.force_n, "on_grid": p.on_grid, "stable": bool(p.margins.stable),
               "spectral_radius": float(p.margins.spectral_radius), "gain_margin_db": finite_or_none(p.margins.gain_margin_db),
               "phase_margin_deg": finite_or_none(p.margins.phase_margin_deg),
               "delay_margin_samples": finite_or_none(p.margins.delay_margin_samples)} for p in pts]
    worst_pm = min(pts, key=lambda p: rank(p.margins, "phase_margin_deg"))
    worst_gm = min(pts, key=lambda p: rank(p.margins, "gain_margin_db"))
    out = {"schedule_on": d.spec.schedule_on, "points": grid,
           "frozen": {"delay_samples": delay, "points": frozen,
                      "worst_phase_margin": {"force_n": worst_pm.force_n,
                                             "phase_margin_deg": finite_or_none(worst_pm.margins.phase_margin_deg)},
                      "worst_gain_margin": {"force_n": worst_gm.force_n,
                                            "gain_margin_db": finite_or_none(worst_gm.margins.gain_margin_db)}},
           "coarse": coarse_intervals(pts)}
    return out


def simulate_text(d, m: dict, tissue) -> str:
    s = d.spec
    ref = s.simulation.reference
    rise = "not reached" if m["rise_time_s"] is None else f"{m['rise_time_s']:.4f} s"
    return "\n".join([
        f"{s.name}: {s.contact.model} controller against a {tissue.model} tissue, "
        f"r = {ref.initial:g} -> {ref.final:g} N at {ref.step_time:g} s, {s.simulation.duration:g} s",
        f"  rise time (10-90 %)  {rise}",
        f"  overshoot            {m['overshoot_n']:.4f} N",
        f"  MFE / STD            {m['mfe_n']:.4f} N / {m['std_n']:.4f} N",
        f"  peak                 {m['peak_n']:.4f} N",
        f"  final error          {m['final_error_n']:+.2e} N",
        "  hold error           " + (f"the run ends before the hold ({HOLD_AFTER_S:g} s after the step)"
                                       if m["hold_rms_error_n"] is None else
                                       f"rms {m['hold_rms_error_n']:.4f} N, max {m['hold_max_error_n']:.4f} N "
                                       f"(from {ref.step_time + HOLD_AFTER_S:g} s)"),
    ])


def safety_text(safe: dict, moving: bool = False) -> str:
    from ..analysis.safety import SAFETY_FLAGS

    seen = ", ".join(safe["faults_seen"]) or "none"
    limit = "no limits.force_max" if safe["force_max_n"] is None else f"limit {safe['force_max_n']:g} N"
    flags = [k for k in SAFETY_FLAGS if safe[k]]
    final = ("not finite" if safe["final_error_n"] is None else f"{safe['final_error_n']:+.3g} N")
    touch = ("never touched" if safe["contact_time_s"] is None else f"first contact at {safe['contact_time_s']:.3f} s")
    if safe["n_recontacts"]:
        peaks = ", ".join(f"{r['peak_n']:.3g} N at {r['t_s']:.3f} s" for r in safe["recontacts"][:3])
        touch += f"; {safe['n_recontacts']} re-contact(s), peaks {peaks}" + (" ..." if safe["n_recontacts"] > 3 else "")
    modes = []
    if "modes" in safe:
        changes = " -> ".join(f"{m['mode']} {m['t']:.3f} s" for m in safe["modes"][:8])
        more = " ..." if len(safe["modes"]) > 8 else ""
        engaged = ("never engaged" if safe["engaged_s"] is None else f"engaged at {safe['engaged_s']:.3f} s")
        modes = [f"  modes                {changes}{more}",
                 f"                       {engaged}, {safe['n_losses']} contact loss(es)"]
    return "\n".join([
        *modes,
        f"  safety               fault bits seen: {seen}",
        f"                       saturated {safe['saturated_s']:.3f} s, out of contact {safe['out_of_contact_s']:.3f} s, "
        f"peak {safe['peak_n']:.4f} N ({limit})",
        f"                       final error {final} (mean over the last tenth of the run; tolerance "
        f"{safe['final_error_tolerance_n']:.3g} N{'; not judged: the surface moves' if moving else ''})",
        *([f"                       {touch}"] if safe["contact_time_s"] != 0.0 or safe["n_recontacts"] else []),
        f"                       {'FLAGGED: ' + ', '.join(flags) if flags else 'no contact loss, force limit, saturation, instability or static error'}",
    ])


def warnings_for(d, generating: bool = False) -> list[str]:
    """Designs that are legal but unwise: they pass, with a clear warning."""
    s = d.spec
    out = []
    mg = d.margins
    if not mg.stable:  # a design is refused first (control/design.check); kept for a loop read back
        out.append(f"the nominal loop is unstable (spectral radius {mg.spectral_radius:.6g})")
    if mg.gain_margin_db < 10:
        out.append(f"gain margin {mg.gain_margin_db:.2f} dB is under 10 dB")
    if mg.phase_margin_deg < 30:
        out.append(f"phase margin {mg.phase_margin_deg:.2f} deg is under 30 deg")
    if mg.gain_interval[0] > 0.5:
        out.append(f"the loop gain may fall only to {mg.gain_interval[0]:.3g}x before the loop is unstable "
                   f"(lower GM {mg.gain_margin_low_db:.2f} dB): a tissue half as stiff destabilizes it")
    if mg.delay_margin_samples < 1:
        out.append(f"delay margin {mg.delay_margin_samples:.2f} samples is under one sample: one more sample of "
                   f"loop delay than designed for ({d.delay}) destabilizes it")
    elif mg.delay_margin_samples < 2:
        out.append(f"delay margin {mg.delay_margin_samples:.2f} samples is under 2 samples "
                   f"({mg.delay_margin_s * 1e3:.3g} ms of loop delay destabilizes it)")
    if d.true_delay != d.delay:
        true = d.margins_with_delay(d.true_delay)
        if not true.stable:  # the eigenvalues decide, not the sign of a wrapped phase
            out.append(f"with the simulation's true delay of {d.true_delay} samples the loop is unstable "
                       f"(a closed-loop pole at |z| = {true.spectral_radius:.6g})")
        elif true.phase_margin_deg < 30 or true.gain_margin_db < 10:
            out.append(f"with the simulation's true delay of {d.true_delay} samples (designed for {d.delay}): "
                       f"PM {true.phase_margin_deg:.2f} deg, GM {true.gain_margin_db:.2f} dB "
                       f"(under 30 deg / 10 dB): design for the delay (robot.delay_samples)")
    if d.scheduled:
        for c in schedule_json(d)["coarse"]:
            out.append(f"the schedule is too coarse between {c['from_n']:g} and {c['to_n']:g} N: the frozen "
                       f"{'phase' if c['margin'] == 'phase_margin_deg' else 'gain'} margin dips {c['dip']:.1f} "
                       f"{c['unit']} below the smaller of the two; add a point near {c['suggest_n']:g} N")
    fast = [p for p in d.poles_s if abs(p) > 0.1 * 2 * math.pi / s.sample_time]
    if fast:
        out.append(f"poles {', '.join(_complex(p) for p in fast)} rad/s are faster than a tenth of the sample rate")
    slow = [p for p in d.poles_s if abs(p) < 1e-3]
    if slow:
        out.append(f"poles {', '.join(_complex(p) for p in slow)} rad/s are slower than 1e-3 rad/s (a time constant "
                   f"over 1000 s): the loop will not track in any practical time (Lr = {d.Lr:.3g})")
    if d.time_varying and s.observer.P0 > 1e6:
        out.append(f"observer.P0 = {s.observer.P0:g} starts the time-varying gain from a huge covariance: expect a "
                   f"large transient in the first samples")
    if s.limits.force_max is not None and s.limits.force_max <= s.force:
        out.append(f"limits.force_max {s.limits.force_max:g} N is at or below the operating force {s.force:g} N: "
                   f"the force fault will trip in normal operation")
    if generating and s.limits.u_max is None:
        out.append("no limits.u_max: the generated controller will not saturate its command")
    return [f"{s.source}: warning: {w}" for w in out]


def _bound(w: dict, unit: str) -> str:
    lo, up = w.get("lower"), w.get("upper")
    parts = ([f">= {lo:.4g}{unit} (proved)"] if lo is not None else []) + \
        ([f"<= {up:.4g}{unit} (a point of the box has it)"] if up is not None else [])
    return " and ".join(parts) or "not computed"


def certify_text(name: str, cert) -> str:
    """``hcsynth certify``'s summary: the verdict, the box, how each part was decided, the worst
    margins' bounds."""
    verdict = {"proved": "PROVED: every frozen loop of the box is Schur-stable",
               "refuted": "REFUTED: a loop of the box is unstable",
               "inconclusive": "INCONCLUSIVE: not every part of the box was proved"}[cert.verdict]
    lines = [f"{name}: certify over the uncertainty box (normal and lognormal within +-{cert.certify_sigma:g} std): "
             f"{verdict}"]
    box = []
    for k, v in cert.box.items():
        if "members" in v:
            box.append(f"tissue: {len(v['members'])} population members")
        elif "values" in v:
            box.append(f"{k} in {{{', '.join(f'{x:g}' for x in v['values'])}}}")
        elif v["low"] == v["high"]:
            box.append(f"{k} = {v['low']:.6g}")
        else:
            box.append(f"{k} {v['low']:.6g} to {v['high']:.6g}")
    lines.append("  box             " + "; ".join(box))
    c = cert.counterexample
    if c is not None:
        t = c["tissue"]
        tis = ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}" for k, v in t.items() if k != "model")
        lines.append(f"  counterexample  {t['model']} ({tis}) at {c['force_n']:.6g} N, robot gain {c['robot_gain']:.6g}, "
                     f"Kv {c['velocity_damping']:g}, delay {c['delay_samples']}: a closed-loop pole at |z| = "
                     f"{c['spectral_radius']:.6g} (--emit-counterexample FILE writes a spec hcsynth simulate runs)")
    for m in cert.method:
        extra = f", {m['boxes_proved']} box(es) proved" if "boxes_proved" in m else ""
        lines.append(f"  {m['verdict']:<15} {m['case']}: {m['theorem']}{extra}")
    if cert.unproved:
        lines.append(f"  unproved        {len(cert.unproved)} sub-boxes, {100 * cert.unproved_fraction:.3g} % of the box "
                     f"(resolution 1/{cert.resolution}); --json lists them")
    for why in cert.reasons:
        lines.append(f"  not covered     {why}")
    if cert.verdict != "refuted":
        w = cert.worst
        lines.append(f"  worst GM        {_bound(w['gain_margin_db'], ' dB')}; lower GM {_bound(w['gain_margin_low_db'], ' dB')}")
        lines.append(f"  worst delay     {_bound(w['delay_margin_samples'], ' samples')}; whole extra samples "
                     f"{_bound(w['delay_margin_int_samples'], '')}")
        lines.append(f"  worst disk      alpha {_bound(w['disk_alpha'], '')}")
    bounds = f" ({cert.bounds_s:.2f} s of it the bounds)" if cert.bounds_s >= 0.005 else ""
    lines.append(f"  {cert.boxes} box(es), {cert.points} loops evaluated by eigenvalues, {cert.elapsed_s:.2f} s{bounds}")
    return "\n".join(lines)
