"""The safety verdicts of one closed-loop run (docs/method.md, "Simulation and metrics"): the
fault bits seen, saturation, contact loss, the force limit, instability (the force diverged,
or the true loop is linearly unstable) and the static error, each a flag ``simulate
--fail-on`` can fail on."""

from __future__ import annotations

import numpy as np

from ..lower.lifecycle import MODE, MODES
from ..lower.model import FAULTS
from .true_loop import true_loop_stable

DIVERGED_FORCE_N = 1e6  # a loop whose force passes this (or is not finite) has diverged

SAFETY_FLAGS = ("contact_loss", "force_limit", "saturated", "unstable", "static_error")
FAIL_ON_DEFAULT = ("unstable", "static_error")  # what simulate exits 1 on unless --fail-on says otherwise
STATIC_ERROR_FRACTION = 0.02  # of |final reference|: a settled loop ends closer than this
STATIC_ERROR_FLOOR_N = 1e-3  # below a millinewton no force sensor tells the difference
FINAL_WINDOW = 0.1  # the final error is the mean of F - r over the last tenth of the run


def final_error(tr, reference, noise_std: float = 0.0) -> tuple[float, float]:
    """(the mean of F - r over the last tenth of the run after the step, the tolerance it is
    held to): STATIC_ERROR_FRACTION of the final reference, at least STATIC_ERROR_FLOOR_N, and
    at least three standard errors of the sensor noise over the window."""
    after = np.nonzero(tr.t >= reference.step_time)[0]
    idx = after if len(after) else np.arange(len(tr.t))
    n = max(1, int(round(FINAL_WINDOW * len(idx))))
    win = idx[-n:]
    err = float(np.mean(tr.F[win] - tr.r[win]))
    tol = max(STATIC_ERROR_FRACTION * abs(float(reference.final)), STATIC_ERROR_FLOOR_N,
              3.0 * float(noise_std) / float(np.sqrt(n)))
    return err, tol


def safety(tr, d) -> dict:
    """What matters most in surgery, of one closed loop: the fault bits seen, the time the
    command was saturated, the time out of contact (F = 0), whether contact was lost after
    first reaching 90 % of the final reference, the peak force against ``limits.force_max``,
    whether the loop is unstable (the force diverged, or the true loop linearized at the
    final reference has a pole outside the unit circle), and the final error (:func:`final_error`)
    with ``static_error`` when it exceeds its tolerance."""
    ts = d.sample_time
    lim = d.spec.limits
    ref = d.spec.simulation.reference
    saturated = np.abs(tr.u) >= lim.u_max if lim.u_max is not None else np.zeros(len(tr.u), bool)
    reached = np.nonzero((tr.t >= ref.step_time) & (tr.F >= 0.9 * ref.final))[0]
    lost = bool(len(reached) and np.any(tr.F[reached[0]:] == 0.0))
    diverged = bool(not np.all(np.isfinite(tr.F)) or np.max(tr.F) > DIVERGED_FORCE_N)
    peak = float(np.max(tr.F))
    err, tol = final_error(tr, ref, d.spec.simulation.noise_std)
    events = contact_events(tr)
    return {
        "faults_seen": [f.name for f in FAULTS if tr.faults & f.bit],
        "saturated_s": float(np.count_nonzero(saturated) * ts),
        "out_of_contact_s": float(np.count_nonzero(tr.F == 0.0) * ts),
        "peak_n": peak,
        "force_max_n": lim.force_max,
        "contact_loss": lost,
        "force_limit": bool(lim.force_max is not None and peak > lim.force_max),
        "saturated": bool(np.any(saturated)),
        "unstable": diverged or not true_loop_stable(d),
        "final_error_n": err if np.isfinite(err) else None,
        "final_error_tolerance_n": tol,
        # a moving surface keeps the error moving: its mean over the last tenth is not a static
        # error (the hold error measures how well the force holds)
        "static_error": bool(not abs(err) <= tol) and not d.spec.simulation.surface.moving,
        **events,
    }


MAX_RECONTACTS = 100  # re-contacts listed (all are counted)


def contact_events(tr) -> dict:
    """When the tissue was first touched (``contact_time_s``: the first sample with F > 0; None
    when never) and every later re-contact after F = 0 (``recontacts``: [{``t_s``, ``peak_n``:
    the largest force until contact is lost again}], the first MAX_RECONTACTS; ``n_recontacts``)."""
    touching = np.asarray(tr.F > 0.0)
    starts = np.nonzero(touching & ~np.concatenate([[False], touching[:-1]]))[0]
    ends = np.nonzero(touching & ~np.concatenate([touching[1:], [False]]))[0]
    first = float(tr.t[starts[0]]) if len(starts) else None
    re = [{"t_s": float(tr.t[a]), "peak_n": float(np.max(tr.F[a:b + 1]))}
          for a, b in zip(starts[1:MAX_RECONTACTS + 1], ends[1:MAX_RECONTACTS + 1])]
    out = {"contact_time_s": first, "recontacts": re, "n_recontacts": max(0, len(starts) - 1)}
    if getattr(tr, "mode", None) is not None:
        out.update(mode_events(tr.t, tr.mode))
    return out


MAX_MODE_CHANGES = 1000  # mode changes listed (all are counted)


def mode_events(t, mode) -> dict:
    """The life cycle's modes over a run (hcsynth.lower.lifecycle): ``modes`` [{``t`` (and ``t_s``,
    the same instant in s), ``mode``: approach | contact | lost}], the mode at the first sample and
    each change after a sample, the first MAX_MODE_CHANGES; ``n_mode_changes``; ``engaged_s``, when
    the controller first engaged the force loop (None: never); ``n_losses``, contact losses."""
    names = {m.bit: m.name.lower() for m in MODES}
    mode = np.asarray(mode)
    change = np.nonzero(mode[1:] != mode[:-1])[0] + 1
    at = np.concatenate([[0], change])
    listed = [{"t": float(t[k]), "t_s": float(t[k]), "mode": names[int(mode[k])]} for k in at[:MAX_MODE_CHANGES + 1]]
    contact = np.nonzero(mode == MODE["CONTACT"])[0]
    return {"modes": listed, "n_mode_changes": int(len(change)),
            "engaged_s": float(t[contact[0]]) if len(contact) else None,
            "n_losses": int(np.sum(mode[change] == MODE["LOST"]))}
