"""What ``hcsynth robustness`` prints and writes: the summary, requirements, per-sample CSV,
and the worst sample as a plain spec."""

from __future__ import annotations

import math
import operator
import re

import numpy as np

from ..analysis.true_loop import loop_spec, shown_duration
from ..errors import SpecError
from ..rng import noise_seeds
from .chunk import ANALYSES
from .summary import PROBABILITIES, measured, summary_metrics

WORST_TEXT = {"failure": "failure", "spectral_radius": "largest spectral radius", "mfe_n": "largest MFE",
              "overshoot_n": "largest overshoot", "peak_n": "largest peak"}
COUNTS = ("n_extrapolated", "n_invalid")  # beyond the measured indentation; out of the law's range (not run)
STATS = ("p5", "p50", "p95", "min", "max")
_OPS = {"<=": operator.le, ">=": operator.ge, "<": operator.lt, ">": operator.gt, "==": operator.eq}
_REQ = re.compile(r"^\s*([a-z_][a-z0-9_]*(?:\.[a-z0-9]+)?)\s*(<=|>=|==|<|>)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
                  r"\s*$")


CERTIFIED = "certified"  # the requirement that hcsynth certify proves the box (summary["certificate"])


class Requirement:
    """``name OP number``: a probability (``p_unstable<=0``) or a statistic of a metric
    (``overshoot_n.p95<0.2``); or ``certified``: every loop of the uncertainty box proved
    Schur-stable by :func:`hcsynth.analysis.certify.certify`. Parsed, never evaluated as code."""

    def __init__(self, text: str):
        if text.strip() == CERTIFIED:
            self.text, self.name, self.op, self.value = CERTIFIED, CERTIFIED, "==", "proved"
            return
        m = _REQ.match(text)
        if not m:
            raise SpecError("<arguments>", "--require", repr(text),
                            "NAME OP NUMBER, e.g. 'p_unstable<=0' or 'overshoot_n.p95<0.2' (OP one of < <= > >= ==), "
                            "or certified")
        self.text, self.name, self.op, self.value = text.strip(), m.group(1), m.group(2), float(m.group(3))
        if self.name in PROBABILITIES + COUNTS:
            return
        metric, _, stat = self.name.partition(".")
        if metric not in summary_metrics() or stat not in STATS:
            raise SpecError("<arguments>", "--require", repr(text),
                            f"a probability ({', '.join(PROBABILITIES)}), a count ({', '.join(COUNTS)}) or "
                            f"METRIC.STAT with METRIC one of "
                            f"{', '.join(summary_metrics())} and STAT one of {', '.join(STATS)}")

    def check_measured(self, analysis: str) -> None:
        """A SpecError when ``robustness --analysis analysis`` does not measure what this requires."""
        key = self.name.partition(".")[0]
        if self.name in (CERTIFIED,) + COUNTS or measured(key, analysis):
            return
        need = " or ".join(a for a in ANALYSES if measured(key, a))
        raise SpecError("<arguments>", "--require", repr(self.text),
                        f"a requirement --analysis {analysis} measures ({key} needs --analysis {need})")

    def measured(self, summary: dict):
        if self.name == CERTIFIED:
            return summary["certificate"]["verdict"]
        if self.name in PROBABILITIES + COUNTS:
            return summary[self.name]
        metric, _, stat = self.name.partition(".")
        return summary["metrics"][metric][stat]

    def caveat(self, summary: dict) -> str | None:
        """For a probability requirement that holds on the samples but not on the whole of their
        95 % confidence interval: what the samples can and cannot say."""
        if self.name not in PROBABILITIES or not self.holds(summary):
            return None
        lo, hi = summary["confidence_95"][self.name]
        edge = hi if self.op in ("<", "<=", "==") else lo
        if _OPS[self.op](edge, self.value):
            return None
        n = summary["samples"] - summary.get("n_invalid", 0)
        return (f"it rests on {n} samples: the 95 % interval of {self.name} reaches {edge:.4g}, beyond {self.value:g}; "
                f"more samples are needed to show it")

    def holds(self, summary: dict) -> bool:
        return self.satisfied(self.measured(summary))

    def satisfied(self, value) -> bool:
        """Whether a measured value meets the requirement (None: not measured, never)."""
        if self.name == CERTIFIED:
            return value == "proved"
        return value is not None and _OPS[self.op](value, self.value)


def text(summary: dict, requirements=()) -> str:
    s = summary
    analysis = s.get("analysis", "both")
    lines = [f"{s['spec']}: {s['samples']} samples (seed {s['seed']}), engine {s['engine']}, "
             f"{s['workers'] or 'no'} workers, {s['seconds']:.1f} s"
             + ("" if analysis == "both" else f", --analysis {analysis}")]
    for k in PROBABILITIES:
        if s[k] is None:
            lines.append(f"  {k:<16} -        (not measured: --analysis {analysis} simulates no closed loop)")
            continue
        lo, hi = s["confidence_95"][k]
        lines.append(f"  {k:<16} {s[k]:.4f}   (95 % interval {lo:.4f} to {hi:.4f})")
    if s["n_invalid"]:
        lines.append(f"  n_invalid        {s['n_invalid']} of {s['samples']} samples drew a tissue without an "
                     f"equilibrium at its references (out of its law's range): not run; the probabilities are "
                     f"over the other {s['samples'] - s['n_invalid']}")
    if s["n_extrapolated"]:
        lines.append(f"  n_extrapolated   {s['n_extrapolated']} of {s['samples']} samples press their tissue deeper "
                     f"than it was measured (its indentation_max_m): the law is extrapolated there")
    lines.append(f"  {'metric (stable samples)':<26} {'p5':>10} {'p50':>10} {'p95':>10} {'min':>10} {'max':>10}")
    for k in summary_metrics():
        if k == "hold_rms_error_n" and not s.get("surface_moving"):  # in the JSON always; here where it tells
            continue
        st = s["metrics"][k]
        row = " ".join(f"{_fmt(st[x]):>10}" for x in STATS)
        lines.append(f"  {k:<26} {row}")
    w = s["worst"]
    p = w["parameters"]
    tis = ", ".join(f"{k} = {v:.5g}" if isinstance(v, float) else f"{k} = {v}"
                    for k, v in p["tissue"].items() if k != "model")
    wm = w["metrics"]
    verdict = (f"linearly UNSTABLE (spectral radius {wm['spectral_radius']:.6g})" if not wm["linear_stable"] else
               f"linearly stable, PM {_fmt(wm['phase_margin_deg'])} deg")
    lines.append(f"  worst (by {WORST_TEXT.get(w['by'], w['by'])}): sample {w['index']}: {p['tissue']['model']} ({tis}), "
                 f"gain {p['robot_gain']:.3f}, Kv {p['velocity_damping']:.3g}, delay {p['delay_samples']}, set-point "
                 f"{p['final_n']:.3f} N; {verdict}" + ("" if analysis == "linear" else f"; MFE {_fmt(wm['mfe_n'])} N"))
    if w["verdicts_disagree"]:
        lines.append("    its linear verdict and its simulation disagree: " + (
            f"linearly unstable, but the simulated force stayed bounded within the run's {s['duration_s']:g} s "
            f"(saturation or contact loss can hold it in a bounded oscillation, or the growth starts later: "
            f"--emit-worst writes a spec long enough to show it)" if not wm["linear_stable"] else
            "the force diverged although the loop linearized at its set-point is stable (the nonlinear tissue, "
            "saturation or contact loss)"))
    dis = s["disagreements"]
    if dis and (dis["linear_unstable_not_diverged"] or dis["diverged_linear_stable"]):
        lines.append(f"  linear verdict and simulation disagree on {dis['linear_unstable_not_diverged']} linearly "
                     f"unstable samples whose force stayed bounded and {dis['diverged_linear_stable']} linearly "
                     f"stable samples that diverged (both counted unstable)")
    for r in requirements:
        lines.append(f"  require {r.text:<28} measured {_fmt(r.measured(s))}: {'ok' if r.holds(s) else 'FAILED'}")
        caveat = r.caveat(s)
        if caveat:
            lines.append(f"    caution: {caveat}")
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def csv_text(per: dict) -> str:
    """One row per sample: the drawn parameters, the metrics, the margins and the flags."""
    keys = list(per)
    out = [",".join(keys)]
    cols = []
    for k in keys:
        v = per[k]
        if v.dtype == bool:
            cols.append(["1" if x else "0" for x in v])
        elif v.dtype.kind in "iu":
            cols.append([str(int(x)) for x in v])
        elif v.dtype.kind in "US":
            cols.append([str(x) for x in v])
        else:
            cols.append(["" if not math.isfinite(x) else repr(float(x)) for x in v])
    for row in zip(*cols):
        out.append(",".join(row))
    return "\n".join(out) + "\n"


def worst_spec(spec, summary: dict) -> dict:
    """A plain spec (no uncertainty block) whose simulation is the worst sample: ``hcsynth
    simulate`` on it reproduces that sample's closed loop."""
    w = summary["worst"]
    p = w["parameters"]
    m = w["metrics"]
    unstable = not m.get("linear_stable", True) and not m.get("diverged")
    out = loop_spec(spec, p["tissue"], p["final_n"], p["robot_gain"], p["velocity_damping"], p["delay_samples"],
                    bias=p["sensor_bias"], noise_std=p["noise_std"],
                    seed=int(noise_seeds(spec.uncertainty.seed, np.array([w["index"]]))[0]),
                    growing=m.get("spectral_radius") if unstable else None)
    fs, a_s = p.get("surface_frequency_scale", 1.0), p.get("surface_amplitude_scale", 1.0)
    if spec.simulation.surface.motion and (fs, a_s) != (1.0, 1.0):  # the sample's own surface, written out
        out["simulation"]["surface"]["motion"] = [{"amplitude": wv.amplitude * a_s, "frequency": wv.frequency * fs,
                                                   "phase": wv.phase} for wv in spec.simulation.surface.motion]
    return out


def worst_duration(spec, worst: dict) -> float:
    """The emitted worst spec's duration (:func:`hcsynth.analysis.true_loop.shown_duration`)."""
    m = worst["metrics"]
    unstable = not m.get("linear_stable", True) and not m.get("diverged")
    return shown_duration(spec, m.get("spectral_radius") if unstable else None)
