"""PNG figures. matplotlib is imported here only, when a plot is asked for."""

from __future__ import annotations

import math

from ..files import atomic_path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


FORMATS = ("png", "pdf", "svg")


def plot_format(path: str) -> str:
    """The figure format a --plot path asks for, from its extension (SpecError otherwise)."""
    from ..errors import SpecError

    ext = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else ""
    if ext not in FORMATS:
        raise SpecError("<arguments>", "--plot", repr(str(path)), "a file ending in .png, .pdf or .svg")
    return ext


def _save(plt, fig, path: str, dpi: int) -> None:
    """Write the figure in the format its extension names, atomically, and free it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=plot_format(path), dpi=dpi)
    plt.close(fig)


def simulation_plot(path: str, d, tr, tissue) -> None:
    """Force and reference (with limits.force_max), the command (with +-limits.u_max), and the
    active state's estimate against time; legends outside the data."""
    import numpy as np

    plt = _pyplot()
    sim = d.spec.simulation
    where = sim.surface.moving or sim.start == "free" or tr.mode is not None  # a fourth panel: robot, surface
    fig, axes = plt.subplots(4 if where else 3, 1, figsize=(9, 10.5 if where else 8), sharex=True,
                             constrained_layout=True)
    lim = d.spec.limits
    ax = axes[0]
    ax.plot(tr.t, tr.r, "k--", lw=1, label="reference r")
    if tr.rf is not None:
        ax.plot(tr.t, tr.rf, "k:", lw=1, label="filtered reference rf")
    if d.spec.simulation.noise_std > 0:
        ax.plot(tr.t, tr.y, color="0.7", lw=0.5, label="measured y")
    ax.plot(tr.t, tr.F, "C0", lw=1.5, label="contact force F")
    if lim.force_max is not None:
        ax.axhline(lim.force_max, color="C3", ls=":", lw=1.2, label=f"force_max {lim.force_max:g} N")
    ax.set_ylabel("force [N]")
    ax.grid(alpha=0.3)
    finite = tr.F[np.isfinite(tr.F)]
    if len(finite) and np.max(np.abs(finite)) > 50 * max(abs(d.spec.simulation.reference.final), 1.0):
        ax.set_yscale("symlog", linthresh=max(1.0, abs(d.spec.simulation.reference.final)))  # a diverging run
    axes[1].plot(tr.t, tr.u, "C1", lw=1, label="command U")
    if lim.u_max is not None:
        for sign in (1, -1):
            axes[1].axhline(sign * lim.u_max, color="C3", ls=":", lw=1.2,
                            label=f"+-u_max {lim.u_max:g} m/s$^2$" if sign > 0 else None)
    axes[1].set_ylabel("command U [m/s$^2$]")
    axes[1].grid(alpha=0.3)
    axes[2].plot(tr.t, tr.p, "C2", lw=1, label="active state p")
    axes[2].set_ylabel("active state p [m/s$^2$]")
    axes[2].grid(alpha=0.3)
    if where:
        ax = axes[3]
        surf = tr.surface if tr.surface is not None else np.zeros(len(tr.t))
        ax.plot(tr.t, 1e3 * surf, "C4", lw=1.2, label="tissue surface x_surf")
        ax.plot(tr.t, 1e3 * tr.x, "C0", lw=1, label="robot x")
        off = tr.F <= 0.0
        if off.any():  # out of contact, shaded
            ax.fill_between(tr.t, 0, 1, where=off, color="C3", alpha=0.12, transform=ax.get_xaxis_transform(),
                            label="out of contact (F = 0)")
        if tr.mode is not None:  # the life cycle's modes out of contact, shaded; each engage marked
            from ..lower.lifecycle import MODE
            for name, color in (("APPROACH", "C9"), ("LOST", "C1")):
                on = tr.mode == MODE[name]
                if on.any():
                    ax.fill_between(tr.t, 0, 1, where=on, color=color, alpha=0.25, step="post",
                                    transform=ax.get_xaxis_transform(), label=f"mode {name.lower()}")
            engaged = np.nonzero((tr.mode[1:] == MODE["CONTACT"]) & (tr.mode[:-1] != MODE["CONTACT"]))[0] + 1
            for i, k in enumerate(engaged):
                for a in (axes[0], ax):
                    a.axvline(tr.t[k], color="C2", ls="--", lw=1, label="engaged (mode contact)" if i == 0 else None)
        ax.set_ylabel("position [mm]\n(into the tissue +)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    for a in axes:  # legends beside the plots: an unstable run fills the whole axes
        a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    axes[-1].set_xlim(tr.t[0], tr.t[-1] + (tr.t[1] - tr.t[0] if len(tr.t) > 1 else 0.0))
    fig.suptitle(f"{d.spec.name}: {d.spec.contact.model} controller on a {tissue.model} tissue")
    _save(plt, fig, path, dpi=110)


def design_plot(path: str, d) -> None:
    """Bode plot of the loop D(z)G(z) with every crossover and margin marked, and the
    closed-loop poles as continuous equivalents s = ln(z)/Ts (readable at 1-2 kHz)."""
    import numpy as np

    plt = _pyplot()
    ts = d.sample_time
    w = np.logspace(-2, math.log10(math.pi / ts), 2000)
    Lw = d.loop().response(w)
    mag_db = 20 * np.log10(np.abs(Lw))
    phase = np.degrees(np.unwrap(np.angle(Lw)))
    mg = d.margins
    fig = plt.figure(figsize=(17, 7.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 3, width_ratios=[1.6, 1.1, 1])
    ax_m = fig.add_subplot(gs[0, 0])
    ax_p = fig.add_subplot(gs[1, 0], sharex=ax_m)
    ax_s = fig.add_subplot(gs[:, 2])
    _nyquist_disk(fig.add_subplot(gs[0, 1]), Lw, mg)
    _sensitivities(fig.add_subplot(gs[1, 1]), w, Lw, mg)
    ax_m.semilogx(w, mag_db, "C0")
    ax_m.axhline(0, color="k", lw=0.8)
    ax_m.set_ylabel("|L| [dB]")
    ax_m.grid(alpha=0.3, which="both")
    if mg.gain_crossover_rad_s:  # the branch where the classical crossover reads -180 + PM
        k = int(np.argmin(np.abs(w - mg.gain_crossover_rad_s)))
        shift = 360.0 * round((phase[k] + 180.0) / 360.0)  # the branch where that crossover is within 180 of -180
        phase = phase - shift
    ax_p.semilogx(w, phase, "C0")
    if d.scheduled:  # the grid's loops, each with the true delay, faint behind the nominal one
        from ..analysis.schedule import frozen_loop

        cmap = plt.get_cmap("viridis")
        for k, g in enumerate(d.schedule):
            Lg = frozen_loop(d, g.spec.force, d.true_delay).response(w)
            ph = np.degrees(np.unwrap(np.angle(Lg)))
            ph = ph - 360.0 * round((ph[len(ph) // 2] - phase[len(ph) // 2]) / 360.0)
            c = cmap(k / max(1, len(d.schedule) - 1))
            ax_m.semilogx(w, 20 * np.log10(np.abs(Lg)), color=c, lw=0.9, alpha=0.8,
                          label=f"schedule {g.spec.force:g} N (true delay {d.true_delay})")
            ax_p.semilogx(w, ph, color=c, lw=0.9, alpha=0.8)
    for level in (-180, -540, 180):
        if phase.min() - 20 < level < phase.max() + 20:
            ax_p.axhline(level, color="k", lw=0.8)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_p.grid(alpha=0.3, which="both")
    for x in mg.gain_crossovers_rad_s:  # every gain crossover
        ax_m.axvline(x, color="C3", ls=":", lw=1)
        ax_p.axvline(x, color="C3", ls=":", lw=1)
    for x in mg.phase_crossovers_rad_s:  # every phase crossover
        ax_m.axvline(x, color="C2", ls=":", lw=1)
        ax_p.axvline(x, color="C2", ls=":", lw=1)
    if mg.gain_crossover_rad_s:
        wgc = mg.gain_crossover_rad_s
        k = int(np.argmin(np.abs(w - wgc)))
        ax_p.annotate("", xy=(wgc, phase[k]), xytext=(wgc, -180.0),
                      arrowprops=dict(arrowstyle="<->", color="C3"))
        ax_p.plot([], [], color="C3", ls=":", label=f"gain crossovers; PM = {mg.phase_margin_deg:.1f} deg at "
                                                    f"{wgc:.3g} rad/s")
        ax_p.plot([], [], color="none", label=f"delay margin {mg.delay_margin_s * 1e3:.3g} ms = "
                                               f"{mg.delay_margin_samples:.2f} samples ("
                                               + ("any" if mg.delay_margin_int == math.inf else
                                                  f"{int(mg.delay_margin_int)}") + " whole samples)")
    ax_p.plot([], [], color="C2", ls=":", label="phase crossovers")
    if mg.phase_crossover_rad_s:
        wpc = mg.phase_crossover_rad_s
        ax_m.annotate("", xy=(wpc, 0), xytext=(wpc, -mg.gain_margin_db),
                      arrowprops=dict(arrowstyle="<->", color="C2"))
        ax_m.plot([], [], color="C2", label=f"GM = {mg.gain_margin_db:.1f} dB at {wpc:.3g} rad/s")
    if mg.gain_margin_low_db is not None and mg.gain_margin_low_rad_s is not None:
        wl = mg.gain_margin_low_rad_s
        ax_m.annotate("", xy=(wl, 0), xytext=(wl, mg.gain_margin_low_db),
                      arrowprops=dict(arrowstyle="<->", color="C4"))
        ax_m.plot([], [], color="C4", label=f"lower GM = {mg.gain_margin_low_db:.1f} dB at {wl:.3g} rad/s")
    k_low, k_high = mg.gain_interval
    ax_m.plot([], [], color="none", label=f"stable for loop gain x [{k_low:.3g}, {k_high:.3g}]; "
                                           f"modulus margin {mg.modulus_margin:.3f}")
    ax_m.legend(loc="upper right", fontsize=8)
    ax_p.legend(loc="lower right", fontsize=8)
    ax_m.set_title("loop L(z) = D(z) G(z), broken at the plant input")
    s_cl = np.array(d.closed_loop_poles)
    s_req = np.array(d.poles_s)
    ax_s.plot(s_cl.real, s_cl.imag, "x", color="C3", ms=8, label="closed-loop poles (plant and AOB)")
    ax_s.plot(s_req.real, s_req.imag, "o", mfc="none", color="C0", ms=11, label="requested feedback poles")
    ax_s.axvline(0, color="k", lw=0.8)
    ax_s.set_xscale("symlog", linthresh=1.0)
    left = min(float(np.min(s_cl.real)), float(np.min(s_req.real)))
    right = max(float(np.max(s_cl.real)), 0.0)
    ax_s.set_xlim(3.0 * left, 3.0 * right + 10.0)
    span = max(float(np.max(np.abs(s_cl.imag))), 1.0)
    ax_s.set_ylim(-1.3 * span, 1.3 * span)
    ax_s.set_xlabel("Re s [rad/s] (symlog)")
    ax_s.set_ylabel("Im s [rad/s]")
    ax_s.set_title("closed-loop poles, s = ln(z) / Ts")
    ax_s.grid(alpha=0.3, which="both")
    ax_s.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"{d.spec.name}: {d.spec.contact.model} design, Ts = {ts * 1e3:g} ms")
    _save(plt, fig, path, dpi=100)


def _nyquist_disk(ax, Lw, mg) -> None:
    """L(e^{jwTs}) (and its mirror) near the critical point, with the disk margin's exclusion
    region: the L for which some gain-and-phase change inside the disk reaches -1 (docs/method.md,
    "Margins"), bounded by L = 1 / (-c + e^{j phi} / alpha) - 1, c = (sigma - 1) / 2."""
    import numpy as np

    ax.plot(Lw.real, Lw.imag, "C0", lw=1.2, label="L(e^{jwTs})")
    ax.plot(Lw.real, -Lw.imag, "C0", lw=0.8, ls="--", alpha=0.6)
    ax.plot([-1.0], [0.0], "x", color="k", ms=9, mew=2, label="critical point -1")
    k = mg.disk
    if k is not None and math.isfinite(k.alpha) and k.alpha > 0:
        c = (k.sigma - 1.0) / 2.0
        phi = np.linspace(0.0, 2.0 * math.pi, 721)
        with np.errstate(divide="ignore", invalid="ignore"):
            edge = 1.0 / (-c + np.exp(1j * phi) / k.alpha) - 1.0
        label = (f"disk exclusion region: alpha = {k.alpha:.3g} (skew {k.sigma:g}); gain x [{k.gain[0]:.3g}, "
                 + ("inf" if not math.isfinite(k.gain[1]) else f"{k.gain[1]:.3g}") + f"], phase +-{k.phase_deg:.1f} deg")
        if abs(c) < 1.0 / k.alpha:  # a bounded disk around -1
            ax.fill(edge.real, edge.imag, color="C3", alpha=0.25, label=label)
        else:
            ok = np.isfinite(edge)
            ax.plot(edge.real[ok], edge.imag[ok], color="C3", label=label)
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlim(-3.0, 2.0)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title("Nyquist near -1, with the disk margin")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)


def _sensitivities(ax, w, Lw, mg) -> None:
    """|S| = |1 / (1 + L)| and |T| = |L / (1 + L)| against frequency, their peaks marked (the
    modulus margin is 1 / max |S|)."""
    import numpy as np

    S = 1.0 / (1.0 + Lw)
    T = Lw * S
    for v, name, col in ((S, "|S|", "C0"), (T, "|T|", "C1")):
        db = 20 * np.log10(np.abs(v))
        i = int(np.argmax(db))
        ax.semilogx(w, db, col, label=f"{name}: peak {db[i]:.2f} dB at {w[i]:.3g} rad/s")
        ax.plot([w[i]], [db[i]], "o", color=col, ms=4)
    ax.axhline(0, color="k", lw=0.6)
    top = float(np.max(20 * np.log10(np.abs(np.concatenate([S, T])))))
    ax.set_ylim(-60.0, max(10.0, top + 5.0))
    if mg.stable and math.isfinite(mg.modulus_margin):
        ax.plot([], [], color="none", label=f"modulus margin {mg.modulus_margin:.3f} = 1 / max |S|")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("[dB]")
    ax.set_title("sensitivity S and complementary sensitivity T")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower left", fontsize=7)


def compare_plot(path: str, rows) -> None:
    """One panel per pole p: each spec's force against time over the reference (the paper's Fig. 11)."""
    plt = _pyplot()
    groups: dict[float, list] = {}
    for r in rows:
        groups.setdefault(round(r.pole_group, 9), []).append(r)
    keys = sorted(groups)
    fig, axes = plt.subplots(len(keys), 1, figsize=(11.5, 3.2 * len(keys)), squeeze=False, constrained_layout=True)
    for ax, key in zip(axes[:, 0], keys):
        first = groups[key][0].trajectory
        refs = {}
        for k, r in enumerate(groups[key]):
            tr = r.trajectory
            ref_key = (tuple(tr.r[:1]), tuple(tr.r[-1:]))
            if ref_key not in refs:
                refs[ref_key] = ax.plot(tr.t, tr.r, "k--", lw=1, label="reference" if not refs else None)
            ax.plot(tr.t, tr.F, color=f"C{k}", lw=1.4, ls=("-", "--", "-.", ":")[k % 4],  # overlapping traces stay
                    label=f"{r.design.spec.contact.model} ({r.design.spec.name})")       # distinguishable
        ax.set_title(f"p = {key:g} rad/s")
        ax.set_ylabel("force [N]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # beside the data, never over it
        ax.set_xlim(first.t[0], first.t[-1] + (first.t[1] - first.t[0]))  # to the last tick (the duration)
    axes[-1, 0].set_xlabel("time [s]")
    tissues = sorted({r.design.spec.simulation.tissue.model for r in rows})
    fig.suptitle(f"force control on a {', '.join(tissues)} tissue: controllers compared")
    _save(plt, fig, path, dpi=100)


def identify_plot(path: str, data, fits) -> None:
    """One test: measured and reconstructed forces with the phases shaded and the selected law's
    parameters; the residuals; force against indentation (the hold a vertical drop); the hold's
    relaxation against log time."""
    import numpy as np

    from ..identify.stats import selected

    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(14, 8.5), constrained_layout=True,
                             gridspec_kw={"height_ratios": [3, 2]})
    (ax_f, ax_h), (ax_r, ax_l) = axes
    ax_r.sharex(ax_f)
    s = data.start
    sel = selected(fits)
    shade = {"ramp": "#dbe9f6", "hold": "#e6f2df", "unload": "#f8e3d4"}
    for name, (a, b) in data.phases.items():
        if b > a:
            for ax in (ax_f, ax_r):
                ax.axvspan(data.t[a], data.t[b - 1], color=shade[name], lw=0, zorder=0)
            ax_f.text((data.t[a] + data.t[b - 1]) / 2, 1.0, name, transform=ax_f.get_xaxis_transform(),
                      ha="center", va="bottom", fontsize=9, color="0.3")
    ax_f.axvline(data.t[s], color="0.4", ls=":", lw=1)
    ax_f.plot(data.t, data.F, color="0.55", lw=2.6, label="measured (offset removed)")
    ax_h.plot(data.x[s:] * 1e3, data.F[s:], color="0.55", lw=2.6, label="measured")
    hold = data.phase_mask("hold")
    th = data.t[hold] - data.t[hold][0] if hold.any() else None
    if th is not None:
        ax_l.plot(th[1:], data.F[hold][1:], color="0.55", lw=2.6, label="measured")
    for k, f in enumerate(fits):
        mine = sel is not None and f.model == sel.model
        lw, ls = (2.2, "-") if mine else (1.0, "-" if not f.degenerate else "--")
        tag = f"{f.model}{' (selected)' if mine else ''}{' degenerate' if f.degenerate else ''}"
        rec = np.where(np.isfinite(f.residual), f.reconstruction, np.nan)  # where it was fitted (not after lift-off)
        ax_f.plot(data.t, rec, color=f"C{k}", lw=lw, ls=ls, label=f"{tag}: MFE {f.mfe_n:.3g} N")
        ax_r.plot(data.t, f.residual, color=f"C{k}", lw=lw, ls=ls, label=f.model)
        ax_h.plot(data.x[s:] * 1e3, rec[s:], color=f"C{k}", lw=lw, ls=ls, label=f.model)
        if th is not None:
            ax_l.plot(th[1:], rec[hold][1:], color=f"C{k}", lw=lw, ls=ls, label=f.model)
    if sel is not None:
        lines = [f"selected: {sel.model}"] + [
            f"{k} = {v:.4g}" + (f" ± {sel.standard_errors[k]:.2g}" if np.isfinite(sel.standard_errors[k]) else "")
            for k, v in sel.parameters.items()] + [f"(standard errors, n_eff = {sel.n_eff:.3g})"]
        ax_f.text(0.99, 0.03, "\n".join(lines), transform=ax_f.transAxes, ha="right", va="bottom", fontsize=9,
                  bbox={"facecolor": "white", "edgecolor": "0.6", "alpha": 0.9})
    ax_r.axhline(0.0, color="0.3", lw=0.8)
    ax_f.set_ylabel("force [N]")
    ax_f.set_title(f"measured and reconstructed force (contact at {data.contact_time_s:.3g} s)", pad=16)
    ax_f.legend(fontsize=8, loc="upper left")
    ax_r.set_xlabel("time [s]")
    ax_r.set_ylabel("residual F - F_rec [N]")
    ax_r.set_title("residuals")
    ax_h.set_xlabel("indentation from the surface [mm]")
    ax_h.set_ylabel("force [N]")
    ax_h.set_title("force against indentation: the hold is the vertical drop")
    ax_l.set_xscale("log")
    ax_l.set_xlabel("time since the hold began [s] (log)")
    ax_l.set_ylabel("force [N]")
    ax_l.set_title("relaxation during the hold")
    for ax in (ax_f, ax_r, ax_h, ax_l):
        ax.grid(alpha=0.3)
    ax_h.legend(fontsize=8, loc="upper left")
    fig.suptitle(f"identification: {data.source.rsplit('/', 1)[-1]}")
    _save(plt, fig, path, dpi=100)


def identify_study_plot(path: str, st) -> None:
    """Several tests: each law's reconstruction error per test (log scale), degenerate fits hollow."""
    import numpy as np

    plt = _pyplot()
    models = st.models
    names = [d.source.rsplit("/", 1)[-1].rsplit(".", 1)[0] for d, _ in st.tests]
    fig, ax = plt.subplots(figsize=(max(8, 0.7 * len(names) + 3), 5), constrained_layout=True)
    width = 0.8 / len(models)
    xs = np.arange(len(names))
    for k, m in enumerate(models):
        fs = [next(f for f in fits if f.model == m) for _, fits in st.tests]
        pos = xs - 0.4 + (k + 0.5) * width
        mfe = [f.mfe_n for f in fs]
        deg = np.array([f.degenerate for f in fs])
        ax.bar(pos[~deg], np.array(mfe)[~deg], width, color=f"C{k}", label=m)
        ax.bar(pos[deg], np.array(mfe)[deg], width, facecolor="none", edgecolor=f"C{k}", hatch="//")
    from matplotlib.patches import Patch

    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(facecolor="none", edgecolor="0.4", hatch="//", label="degenerate (never selected)"))
    ax.set_yscale("log")
    ax.set_xticks(xs, names, rotation=45, ha="right")
    ax.set_ylabel("MFE of the reconstruction [N] (log)")
    ax.set_title(f"each law's error on {len(names)} tests")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(handles=handles, fontsize=8, ncols=min(4, len(models) + 1))
    _save(plt, fig, path, dpi=100)


def robustness_plot(path: str, spec, res, requirements=()) -> None:
    """Per metric (rows): its histogram over the stable samples with the requirement lines,
    then the metric against each uncertain parameter, failing samples marked."""
    import numpy as np

    from ..robust.summary import measured

    plt = _pyplot()
    per = res.per_sample
    analysis = res.summary.get("analysis", "both")
    metrics = [(k, label) for k, label in
               (("mfe_n", "MFE [N]"), ("overshoot_n", "overshoot [N]"), ("gain_margin_db", "GM [dB]"),
                ("phase_margin_deg", "PM [deg]"), ("delay_margin_samples", "delay margin [samples]"))
               if measured(k, analysis) and (analysis != "both" or k != "gain_margin_db")]
    if spec.simulation.surface.moving and measured("hold_rms_error_n", analysis):
        metrics.insert(2, ("hold_rms_error_n", "hold error, rms [N]"))
    unc = spec.uncertainty
    params = [(f"tissue.{k}", f"tissue {k}") for k, v in unc.tissue.items() if v.uncertain]
    if unc.population:
        params.append(("tissue.K", "tissue K (population)"))
    params += [(key, label) for key, label, dist in
               (("robot_gain", "robot gain", unc.gain), ("velocity_damping", "Kv [1/s]", unc.velocity_damping),
                ("delay_samples", "delay [samples]", unc.delay_samples), ("noise_std", "noise std [N]", unc.noise_std),
                ("sensor_bias", "bias [N]", unc.bias), ("final_n", "set-point [N]", unc.final),
                ("surface_frequency_scale", "surface frequency x", unc.surface_frequency),
                ("surface_amplitude_scale", "surface amplitude x", unc.surface_amplitude)) if dist.uncertain]
    failing = per["unstable"] | per["contact_loss"] | per["force_limit"] | per["overshoot"]
    stable = ~per["unstable"]
    cols = 1 + max(1, len(params))
    fig, axes = plt.subplots(len(metrics), cols, figsize=(3.1 * cols, 2.6 * len(metrics)), squeeze=False,
                             constrained_layout=True)
    for r, (key, label) in enumerate(metrics):
        v = per[key]
        ax = axes[r, 0]
        good = np.round(v[stable & np.isfinite(v)], 9)  # rounding residue (1e-13 N) shown as 0
        if len(good):
            ax.hist(good, bins=40, color="C0", alpha=0.8)
        for req in requirements:
            if req.name.split(".")[0] == key:
                ax.axvline(req.value, color="C3", ls="--", lw=1.2, label=f"require {req.op} {req.value:g}")
                ax.legend(fontsize=7, loc="upper right")
        ax.set_xlabel(label + " (stable samples)")
        ax.set_ylabel("samples")
        ax.grid(alpha=0.3)
        for c, (pkey, plabel) in enumerate(params, 1):
            ax = axes[r, c]
            x = per[pkey]
            shown = np.isfinite(v) & (per["linear_stable"] if "margin" in key else True)  # no margins of unstable loops
            ok = ~failing & shown
            bad = failing & shown
            ax.plot(x[ok], v[ok], ".", ms=3, color="C0", alpha=0.6, label="passing")
            ax.plot(x[bad], v[bad], "x", ms=3.5, color="C3", alpha=0.7, label="failing")
            if key in ("mfe_n", "overshoot_n", "hold_rms_error_n") and np.any(v[ok] > 0):
                ax.set_yscale("symlog", linthresh=max(1e-3, float(np.nanmin(v[ok][v[ok] > 0]))))
            ax.set_xlabel(plabel)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if r == 0 and c == 1:
                ax.legend(fontsize=7, loc="upper left")
        if not params:
            axes[r, 1].set_axis_off()
    s = res.summary

    def p(k):
        return "-" if s[k] is None else f"{s[k]:.3f}"
    import textwrap

    title = (f"{spec.name}: {s['samples']} samples{'' if analysis == 'both' else f' (--analysis {analysis})'}; "
             f"P(unstable) = {p('p_unstable')}, P(contact loss) = {p('p_contact_loss')}, "
             f"P(force limit) = {p('p_force_limit')}, P(overshoot) = {p('p_overshoot')} (failing: any of these; "
             f"margins of linearly stable loops only)")
    fig.suptitle("\n".join(textwrap.wrap(title, width=max(60, int(37 * cols)))), fontsize=9)  # fits narrow figures
    _save(plt, fig, path, dpi=90)


def tune_plot(path: str, res) -> None:
    """The tuning trace: the objective of every closed-loop candidate against its evaluation
    (feasible filled, infeasible hollow, the winner starred, the best so far as a line), and
    the objective against the slack of the tightest requirement (< 0: violated)."""
    import numpy as np

    from ..tuning.output import sense

    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    scored = [c for c in res.trace if c.objective is not None]
    for ok, style in ((True, dict(marker="o", ls="", color="C0", label="meets the requirements")),
                      (False, dict(marker="o", ls="", mfc="none", color="C3", label="misses one"))):
        pts = [c for c in scored if c.feasible == ok]
        a1.plot([c.index for c in pts], [c.objective for c in pts], **style)
    feas = sorted((c for c in scored if c.feasible), key=lambda c: c.index)
    if feas:
        best = (np.maximum if sense(res) == "maximize" else np.minimum).accumulate([c.objective for c in feas])
        a1.step([c.index for c in feas], best, where="post", color="C0", lw=1, label="best so far")
    if res.best is not None:
        a1.plot([res.best.index], [res.best.objective], marker="*", ms=16, color="C2", ls="", label="written")
    screened = [c for c in res.trace if c.objective is None]
    a1.set_title(f"{len(res.trace)} candidates ({len(screened)} stopped by a screen, not shown)")
    a1.set_xlabel("evaluation")
    a1.set_ylabel(res.objective)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)

    def slack(c):
        out = []
        for r in res.requirements:
            v = c.values.get(r.text)
            if v is None or r.name == "certified":
                continue
            s = (r.value - v) if r.op in ("<", "<=") else (v - r.value)
            out.append(s / max(abs(r.value), 1e-3))
        return min(out) if out else None

    pts = [(slack(c), c) for c in scored]
    pts = [(s, c) for s, c in pts if s is not None]
    if pts:
        a2.scatter([s for s, _ in pts], [c.objective for _, c in pts], c=["C0" if c.feasible else "C3" for _, c in pts])
        a2.axvline(0.0, color="k", lw=0.8)
        a2.set_xlabel("slack of the tightest requirement (relative; < 0 violated)")
    else:
        a2.text(0.5, 0.5, "no requirement measured on the common draws", ha="center", transform=a2.transAxes)
    a2.set_ylabel(res.objective)
    a2.grid(alpha=0.3)
    fig.suptitle(f"hcsynth tune: {sense(res)} {res.objective} over {res.settings['samples']} common draws")
    _save(plt, fig, path, dpi=100)
