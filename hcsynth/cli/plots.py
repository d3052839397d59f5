"""PNG figures. matplotlib is imported here only, when a plot is asked for."""

from __future__ import annotations

from ..files import atomic_path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def simulation_plot(path: str, d, tr, tissue) -> None:
    """Force and reference, the command, and the active state's estimate against time."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True, constrained_layout=True)
    ax = axes[0]
    ax.plot(tr.t, tr.r, "k--", lw=1, label="reference r")
    if d.spec.simulation.noise_std > 0:
        ax.plot(tr.t, tr.y, color="0.7", lw=0.5, label="measured y")
    ax.plot(tr.t, tr.F, "C0", lw=1.5, label="contact force F")
    ax.set_ylabel("force [N]")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    axes[1].plot(tr.t, tr.u, "C1", lw=1)
    axes[1].set_ylabel("command U [m/s$^2$]")
    axes[1].grid(alpha=0.3)
    axes[2].plot(tr.t, tr.p, "C2", lw=1)
    axes[2].set_ylabel("active state p")
    axes[2].set_xlabel("time [s]")
    axes[2].grid(alpha=0.3)
    fig.suptitle(f"{d.spec.name}: {d.spec.contact.model} controller on a {tissue.model} tissue")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def design_plot(path: str, d) -> None:
    """Bode plot of the loop D(z)G(z) with both margins marked, and the closed-loop pole map."""
    import math

    import numpy as np

    from ..control.margins import loop_response

    plt = _pyplot()
    ts = d.sample_time
    w = np.logspace(-2, math.log10(math.pi / ts), 2000)
    Lw = loop_response(d.discrete, d.Phi_a, d.Gamma_a, d.C_a, d.L_aug, d.kalman_gain, w)
    mag_db = 20 * np.log10(np.abs(Lw))
    phase = np.degrees(np.unwrap(np.angle(Lw)))
    # show the phase in the branch where the high-frequency crossover reads as -180 +- 180
    mg = d.margins
    fig = plt.figure(figsize=(11, 7), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.6, 1])
    ax_m = fig.add_subplot(gs[0, 0])
    ax_p = fig.add_subplot(gs[1, 0], sharex=ax_m)
    ax_z = fig.add_subplot(gs[:, 1])
    ax_m.semilogx(w, mag_db, "C0")
    ax_m.axhline(0, color="k", lw=0.8)
    ax_m.set_ylabel("|L| [dB]")
    ax_m.grid(alpha=0.3, which="both")
    if mg.gain_crossover_rad_s:
        k = int(np.argmin(np.abs(w - mg.gain_crossover_rad_s)))
        shift = 360.0 * round((phase[k] + 180.0 - mg.phase_margin_deg) / 360.0)
        phase = phase - shift
    ax_p.semilogx(w, phase, "C0")
    ax_p.axhline(-180, color="k", lw=0.8)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_p.grid(alpha=0.3, which="both")
    if mg.gain_crossover_rad_s:
        wgc = mg.gain_crossover_rad_s
        ax_m.axvline(wgc, color="C3", ls=":", lw=1)
        ax_p.axvline(wgc, color="C3", ls=":", lw=1)
        ax_p.annotate("", xy=(wgc, -180 + mg.phase_margin_deg), xytext=(wgc, -180),
                      arrowprops=dict(arrowstyle="<->", color="C3"))
        ax_p.plot([], [], color="C3", label=f"PM = {mg.phase_margin_deg:.1f} deg at {wgc:.3g} rad/s")
    if mg.phase_crossover_rad_s:
        wpc = mg.phase_crossover_rad_s
        ax_m.axvline(wpc, color="C2", ls=":", lw=1)
        ax_m.annotate("", xy=(wpc, 0), xytext=(wpc, -mg.gain_margin_db),
                      arrowprops=dict(arrowstyle="<->", color="C2"))
        ax_m.plot([], [], color="C2", label=f"GM = {mg.gain_margin_db:.1f} dB at {wpc:.3g} rad/s")
    ax_m.legend(loc="upper right")
    if mg.gain_crossover_rad_s:
        ax_p.legend(loc="lower left")
    ax_m.set_title("loop L(z) = D(z) G(z), broken at the plant input")
    theta = np.linspace(0, 2 * np.pi, 400)
    ax_z.plot(np.cos(theta), np.sin(theta), "k", lw=0.8)
    zc = np.exp(np.array(d.closed_loop_poles) * ts)
    ax_z.plot(zc.real, zc.imag, "x", color="C3", ms=8, label="closed-loop poles")
    zr = np.array(d.poles_z)
    ax_z.plot(zr.real, zr.imag, "o", mfc="none", color="C0", ms=10, label="requested feedback poles")
    ax_z.set_aspect("equal")
    ax_z.set_xlabel("Re z")
    ax_z.set_ylabel("Im z")
    ax_z.set_title("pole map (z-plane)")
    ax_z.grid(alpha=0.3)
    ax_z.legend(loc="lower left", fontsize=8)
    fig.suptitle(f"{d.spec.name}: {d.spec.contact.model} design, Ts = {ts * 1e3:g} ms")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def compare_plot(path: str, rows) -> None:
    """One panel per pole p: each spec's force against time over the reference (the paper's Fig. 11)."""
    plt = _pyplot()
    groups: dict[float, list] = {}
    for r in rows:
        groups.setdefault(round(r.pole_group, 9), []).append(r)
    keys = sorted(groups)
    fig, axes = plt.subplots(len(keys), 1, figsize=(9, 3.2 * len(keys)), squeeze=False, constrained_layout=True)
    for ax, key in zip(axes[:, 0], keys):
        first = groups[key][0].trajectory
        refs = {}
        for k, r in enumerate(groups[key]):
            tr = r.trajectory
            ref_key = (tuple(tr.r[:1]), tuple(tr.r[-1:]))
            if ref_key not in refs:
                refs[ref_key] = ax.plot(tr.t, tr.r, "k--", lw=1, label="reference" if not refs else None)
            ax.plot(tr.t, tr.F, color=f"C{k}", lw=1.4,
                    label=f"{r.design.spec.contact.model} ({r.design.spec.name})")
        ax.set_title(f"p = {key:g} rad/s")
        ax.set_ylabel("force [N]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        ax.set_xlim(first.t[0], first.t[-1])
    axes[-1, 0].set_xlabel("time [s]")
    tissues = sorted({r.design.spec.simulation.tissue.model for r in rows})
    fig.suptitle(f"force control on a {', '.join(tissues)} tissue: controllers compared")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def identify_plot(path: str, data, fits) -> None:
    """Measured and reconstructed forces (whole test and its transient) and the hysteresis (Fig. 5)."""
    from ..identify import TRANSIENT_S

    plt = _pyplot()
    fig, (ax_t, ax_z, ax_h) = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    s = data.start
    t0 = data.t[s]
    zoom = (data.t >= t0) & (data.t <= t0 + TRANSIENT_S)
    for ax, sel in ((ax_t, slice(None)), (ax_z, zoom)):
        ax.plot(data.t[sel], data.F[sel], color="0.55", lw=2.5, label="measured (offset removed)")
    ax_h.plot(data.x[s:] * 1e3, data.F[s:], color="0.55", lw=2.5, label="measured")
    for k, f in enumerate(fits):
        ax_t.plot(data.t, f.reconstruction, color=f"C{k}", lw=1.2, label=f"{f.model} (MFE {f.mfe_n:.3f} N)")
        ax_z.plot(data.t[zoom], f.reconstruction[zoom], color=f"C{k}", lw=1.2,
                  label=f"{f.model} (MFE {f.transient_mfe_n:.3f} N)")
        ax_h.plot(data.x[s:] * 1e3, f.reconstruction[s:], color=f"C{k}", lw=1.2, label=f.model)
    for ax, title in ((ax_t, "measured and reconstructed force"),
                      (ax_z, f"transient: first {TRANSIENT_S:g} s of contact")):
        ax.set_xlabel("time [s]")
        ax.set_ylabel("force [N]")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax_h.set_xlabel("indentation x [mm]")
    ax_h.set_ylabel("force [N]")
    ax_h.set_title("force-indentation hysteresis")
    ax_h.grid(alpha=0.3)
    ax_h.legend(fontsize=8)
    fig.suptitle(f"identification: {data.source.rsplit('/', 1)[-1]}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
