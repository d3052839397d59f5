"""What ``hcsynth robustness`` prints and writes: the summary, requirements, per-sample CSV,
and the worst sample as a plain spec."""

from __future__ import annotations

import math
import operator

import numpy as np

from ..analysis.true_loop import loop_spec, shown_duration
from ..errors import SpecError
from ..spec import REQUIREMENT_SYNTAX
from ..rng import noise_seeds
from .chunk import ANALYSES
from .summary import PROBABILITIES, measured, summary_metrics

WORST_TEXT = {"failure": "failure", "spectral_radius": "largest spectral radius", "mfe_n": "largest MFE",
              "overshoot_n": "largest overshoot", "peak_n": "largest peak"}
COUNTS = ("n_extrapolated", "n_invalid")  # beyond the measured indentation; out of the law's range (not run)
STATS = ("p5", "p50", "p95", "min", "max")
_OPS = {"<=": operator.le, ">=": operator.ge, "<": operator.lt, ">": operator.gt, "==": operator.eq}


CERTIFIED = "certified"  # the requirement that hcsynth certify proves the box (summary["certificate"])
VERIFIED = "verified"  # every target and precision equal to the reference (hcsynth verify; the dossier)
MISRA_CLEAN = "misra_clean"  # no finding of cppcheck's MISRA C:2012 addon on the generated C (the dossier)
#: the design's own margins a requirement can name as MARGIN.design (hcsynth design --json's margins;
#: disk_alpha its disk margin's alpha)
DESIGN_MARGINS = ("phase_margin_deg", "gain_margin_db", "gain_margin_low_db", "delay_margin_s",
                  "delay_margin_samples", "modulus_margin", "disk_alpha")
FOOTPRINTS = ("flash_bytes", "ram_bytes")  # FOOTPRINT.m4 (the float controller, -Os), FOOTPRINT.host (-O2)
FOOTPRINT_TARGETS = ("m4", "host")
#: what measures each kind of requirement: the robustness run, certify, the design, verify, MISRA, footprint
KINDS = ("robustness", "certified", "design", "verified", "misra", "footprint")


class Requirement:
    """``name OP number``: a probability (``p_unstable<=0``) or a statistic of a metric
    (``overshoot_n.p95<0.2``) of the robustness run; a margin of the design
    (``phase_margin_deg.design>=45``); a footprint (``flash_bytes.m4<=4096``); or a keyword:
    ``certified`` (every loop of the uncertainty box proved Schur-stable by
    :func:`hcsynth.analysis.certify.certify`), ``verified`` (every compiled target and precision
    equal to the reference), ``misra_clean``. Parsed (hcsynth.spec.REQUIREMENT_SYNTAX), never
    evaluated as code. ``kind`` (:data:`KINDS`) names what measures it."""

    def __init__(self, text: str, source: str = "<arguments>", field: str = "--require"):
        self.entry = None  # the spec's requirements entry (id, text) it comes from, if any
        word = text.strip() if isinstance(text, str) else ""
        if word in (CERTIFIED, VERIFIED, MISRA_CLEAN):
            self.text, self.name, self.op, self.value = word, word, "==", True
            self.kind = {CERTIFIED: "certified", VERIFIED: "verified", MISRA_CLEAN: "misra"}[word]
            if word == CERTIFIED:
                self.value = "proved"
            return
        m = REQUIREMENT_SYNTAX.match(text) if isinstance(text, str) else None
        if not m:
            raise SpecError(source, field, repr(text),
                            "NAME OP NUMBER, e.g. 'p_unstable<=0' or 'overshoot_n.p95<0.2' (OP one of < <= > >= ==), "
                            "or certified, verified, misra_clean")
        self.text, self.name, self.op, self.value = text.strip(), m.group(1), m.group(2), float(m.group(3))
        self.kind = "robustness"
        if self.name in PROBABILITIES + COUNTS:
            return
        metric, _, stat = self.name.partition(".")
        if stat == "design" and metric in DESIGN_MARGINS:
            self.kind = "design"
            return
        if metric in FOOTPRINTS and stat in FOOTPRINT_TARGETS:
            self.kind = "footprint"
            return
        if metric not in summary_metrics() or stat not in STATS:
            raise SpecError(source, field, repr(text),
                            f"a probability ({', '.join(PROBABILITIES)}), a count ({', '.join(COUNTS)}), "
                            f"METRIC.STAT with METRIC one of {', '.join(summary_metrics())} and STAT one of "
                            f"{', '.join(STATS)}, MARGIN.design with MARGIN one of {', '.join(DESIGN_MARGINS)}, "
                            f"{'/'.join(FOOTPRINTS)}.{'/'.join(FOOTPRINT_TARGETS)}, or certified, verified, misra_clean")

    @property
    def robustness(self) -> bool:
        """Whether a robustness run (with its certificate on request) measures it."""
        return self.kind in ("robustness", "certified")

    def check_measured(self, analysis: str) -> None:
        """A SpecError when ``robustness --analysis analysis`` does not measure what this requires."""
        if not self.robustness:
            raise SpecError("<arguments>", "--require", repr(self.text),
                            f"a requirement hcsynth robustness measures ({self.text} is the dossier's: hcsynth report)")
        key = self.name.partition(".")[0]
        if self.name in (CERTIFIED,) + COUNTS or measured(key, analysis):
            return
        need = " or ".join(a for a in ANALYSES if measured(key, a))
        raise SpecError("<arguments>", "--require", repr(self.text),
                        f"a requirement --analysis {analysis} measures ({key} needs --analysis {need})")

    def measured(self, summary: dict):
        """The value measured: ``summary`` is a robustness summary (with ``certificate`` when
        certified is required), and for the dossier's kinds also ``design_margins``, ``verified``,
        ``misra`` and ``footprint`` (hcsynth.cli.dossier)."""
        if self.kind == "certified":
            return summary["certificate"]["verdict"]
        if self.kind == "verified":
            return summary["verified"]
        if self.kind == "misra":
            return summary["misra"]["findings"] == 0 if summary["misra"]["ran"] else None
        metric, _, stat = self.name.partition(".")
        if self.kind == "design":
            return summary["design_margins"][metric]
        if self.kind == "footprint":
            return (summary["footprint"].get(stat) or {}).get(metric)
        if self.name in PROBABILITIES + COUNTS:
            return summary[self.name]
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
        if self.kind == "certified":
            return value == "proved"
        if self.kind in ("verified", "misra"):
            return value is True
        return value is not None and _OPS[self.op](value, self.value)


def spec_requirements(spec, robustness_only: bool = False) -> list:
    """The spec's ``requirements`` as :class:`Requirement` (with their entries' id and text: ``entry``);
    ``robustness_only``: those a robustness run measures."""
    out = []
    for i, e in enumerate(spec.requirements):
        r = Requirement(e.require, spec.source, f"requirements[{i}]")
        r.entry = e
        if r.robustness or not robustness_only:
            out.append(r)
    return out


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
