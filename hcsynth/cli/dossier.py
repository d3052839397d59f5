"""``hcsynth report``: the design dossier (docs/method.md, "Requirements and the dossier").

One command gathers the evidence the other commands print, from the same functions (``design
--json``'s :func:`hcsynth.cli.report.design_json`, ``robustness``, ``certify``'s ``as_json``,
``verify``'s :func:`hcsynth.cli.report.verify_json`, the MISRA check of
:mod:`hcsynth.backends.misra`, the footprint of :mod:`hcsynth.backends.footprint`), evaluates the
spec's ``requirements`` (and ``--require``) against it, and writes ``report.json`` (for machines)
and ``index.html`` (one self-contained page: styles inline, plots as inline SVG, nothing loaded
from a network).
"""

from __future__ import annotations

import hashlib
import html
import os
import re
import tempfile
import time
from pathlib import Path

from ..version import __version__

SECTIONS = ("identity", "task", "design", "robustness", "certificate", "verification", "misra", "footprint",
            "traceability", "hazards")
TITLES = {"identity": "Identity", "task": "The task", "design": "The design", "robustness": "Robustness",
          "certificate": "The certificate", "verification": "Verification", "misra": "MISRA C:2012",
          "footprint": "Footprint", "traceability": "Traceability", "hazards": "Hazards"}


def gather(spec_path: str, require=(), samples: int | None = None, workers: int = 0, progress=None) -> dict:
    """The dossier's content (report.json) and the figures' inputs: (document, context)."""
    from ..analysis.certify import as_json, certify
    from ..backends import TARGETS, render
    from ..backends.misra import misra
    from ..control.design import design
    from ..lower.model import lower
    from ..robust import report as rep
    from ..robust.run import robustness
    from ..sim.simulate import simulate
    from ..spec import load_spec
    from ..verify import verify
    from .report import design_json, verify_json

    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    spec = load_spec(spec_path)
    requirements = rep.spec_requirements(spec) + [rep.Requirement(r) for r in require]
    d = design(spec)
    say("report: the design")
    dj = design_json(d)
    models = {p: lower(d, p) for p in ("double", "float")}
    files = []
    for target in TARGETS:
        for p, model in models.items():
            for name, text in render(model, target).items():
                files.append({"target": target, "precision": p, "file": name, "bytes": len(text.encode()),
                              "sha256": hashlib.sha256(text.encode()).hexdigest()})
    res = cert = None
    if spec.uncertainty is not None:
        say("report: robustness")
        res = robustness(spec, samples=samples, workers=workers, progress=progress)
        say("report: certify")
        mapper = None
        if workers:
            from ..robust.cluster import certify_mapper

            mapper = certify_mapper(workers, None, f"hcsynth-report-{spec.sha256()[:16]}")
        cert = as_json(certify(d, progress=progress, mapper=mapper))
    say("report: verify (every target, double and float), MISRA C:2012 (cppcheck), footprint")
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(4) as pool:  # compilers and checkers side by side, each in its own folder
        checks = {p: pool.submit(verify, d, tuple(TARGETS), p) for p in models}
        mis_job = pool.submit(misra, list(models.values()))
        foot_job = pool.submit(_footprints, spec, models)
        comparisons = [c for p in models for c in checks[p].result()]
        mis, foot = mis_job.result(), foot_job.result()
    verified = all(c.ok for c in comparisons)
    summary = res.summary if res is not None else None
    evidence = {**(summary or {}), "certificate": cert, "design_margins": _design_margins(dj["margins"]),
                "verified": verified, "misra": mis,
                "footprint": {k: v for k, v in foot.items() if v.get("measured")}}
    cli = iter(range(1, len(requirements) + 1))  # --require's ids: CLI-1, CLI-2, ... in their order
    reqs = [_requirement(r, r.entry.id if r.entry else f"CLI-{next(cli)}", evidence, summary, cert, comparisons, mis,
                         foot) for r in requirements]
    tr = simulate(d)
    doc = {
        "hcsynth_version": __version__, "format_version": 1, "name": spec.name,
        "spec_file": os.path.basename(spec_path), "spec_sha256": spec.generation_sha256(),
        "spec_file_sha256": hashlib.sha256(Path(spec_path).read_bytes()).hexdigest(),
        "generated_files": files,
        "task": _task(spec, d),
        "design": {k: dj[k] for k in ("linearization", "L", "Lr", "kalman_gain", "closed_loop_poles_rad_s",
                                      "requested_poles_rad_s", "delay_samples")},
        "margins": dj["margins"],
        "robustness": summary,
        "certify": cert,
        "verify": verify_json(spec.name, comparisons),
        "misra": mis,
        "footprint": foot,
        "requirements": reqs,
        "hazards": _hazards(spec, dj["margins"], summary, cert, comparisons),
        "ok": all(r["status"] == "pass" for r in reqs),
    }
    doc["seconds"] = time.perf_counter() - t0
    return doc, {"design": d, "spec": spec, "result": res, "trajectory": tr, "requirements": requirements}


def _footprints(spec, models) -> dict:
    """The host's (the spec's precision, -O2) and the Cortex-M4's (float, -Os) footprint, or why not."""
    from ..backends.footprint import M4, footprint, host_tool, missing
    from ..backends.toolchain import ToolchainError

    foot = {}
    for key, tool, model, opt in (("host", None, models[spec.precision], "-O2"), ("m4", M4, models["float"], "-Os")):
        try:
            tool = tool or host_tool()
        except ToolchainError as e:  # no host compiler: the footprint says so
            foot[key] = {"measured": False, "why": str(e)}
            continue
        lack = missing(tool)
        if lack:
            foot[key] = {"measured": False, "why": "missing " + ", ".join(lack)}
            continue
        f = footprint(model, tool, (opt,))
        foot[key] = {"measured": True, "compiler": " ".join([tool["cc"], *tool["flags"]]), "opt": opt,
                     "precision": model.numeric.name, "flash_bytes": f[opt]["flash"], "ram_bytes": f[opt]["ram"],
                     "text_bytes": f[opt]["text"], "rodata_bytes": f[opt]["rodata"], "stack_bytes": f[opt]["stack"],
                     "state_bytes": f["state_bytes"]}
    return foot


def _design_margins(mj: dict) -> dict:
    out = {k: mj.get(k) for k in ("phase_margin_deg", "gain_margin_db", "gain_margin_low_db", "delay_margin_s",
                                  "delay_margin_samples", "modulus_margin")}
    out["disk_alpha"] = (mj.get("disk") or {}).get("alpha")
    return out


def _task(spec, d) -> dict:
    sim = spec.simulation
    return {"contact": spec.contact.as_dict(), "sample_time_s": spec.sample_time,
            "velocity_damping_per_s": spec.velocity_damping, "force_n": spec.force,
            "schedule_n": list(spec.schedule), "delay_samples": spec.delay_samples,
            "limits": {"u_max_m_s2": spec.limits.u_max, "force_max_n": spec.limits.force_max,
                       "force_valid_max_n": spec.limits.force_valid_max},
            "observer": {"Qx": spec.observer.Qx, "Qp": spec.observer.Qp, "R": spec.observer.R,
                         "gain": spec.observer.gain},
            "poles_rad_s": [[p.real, p.imag] for p in spec.poles],
            "lifecycle": None if spec.lifecycle is None else {
                "approach_velocity_m_s": spec.lifecycle.approach_velocity,
                "contact_force_n": spec.lifecycle.contact_force, "loss_force_n": spec.lifecycle.loss_force},
            "simulation_tissue": sim.tissue.as_dict(), "precision": spec.precision}


def _requirement(r, rid, evidence, summary, cert, comparisons, mis, foot) -> dict:
    """One traceability row: the requirement, what measured it, its value and verdict."""
    row = {"id": rid, "text": r.entry.text if r.entry else "", "require": r.text}
    if r.kind == "robustness" and summary is None or r.kind == "certified" and cert is None:
        return {**row, "status": "fail", "value": None, "evidence": "not measured: the spec has no uncertainty block"}
    if r.kind == "footprint" and r.name.partition(".")[2] not in evidence["footprint"]:
        why = foot.get(r.name.partition(".")[2], {}).get("why", "not measured")
        return {**row, "status": "fail", "value": None, "evidence": f"footprint not measured: {why}"}
    if r.kind == "misra" and not mis["ran"]:
        return {**row, "status": "fail", "value": None, "evidence": "MISRA check not run: cppcheck is missing"}
    value = r.measured(evidence)
    ok = r.holds(evidence)
    if r.kind == "robustness":
        where = (f"hcsynth robustness: {summary['samples']} samples (seed {summary['seed']})"
                 + (f", 95 % interval {summary['confidence_95'][r.name][0]:.4g} to "
                    f"{summary['confidence_95'][r.name][1]:.4g}" if r.name in summary.get("confidence_95", {}) else ""))
        caveat = r.caveat(summary)
        if caveat:
            where += f"; caution: {caveat}"
    elif r.kind == "certified":
        where = f"hcsynth certify: {cert['verdict']} over the box of the uncertainty block"
    elif r.kind == "design":
        margin = r.name.partition(".")[0]
        where = "hcsynth design --json: margins." + ("disk.alpha" if margin == "disk_alpha" else margin)
    elif r.kind == "verified":
        where = (f"hcsynth verify: {len(comparisons)} comparisons (every target, double and float), max |du| "
                 f"{max(c.max_abs_diff for c in comparisons):.3g}")
    elif r.kind == "misra":
        where = f"{mis['version']} MISRA C:2012 addon: {mis['findings']} findings, deviations " + (
            ", ".join(x["id"] for x in mis["deviations"]) or "none")
    else:
        f = foot[r.name.partition(".")[2]]
        where = f"{f['compiler']} {f['opt']} ({f['precision']}): flash {f['flash_bytes']} B, RAM {f['ram_bytes']} B"
    return {**row, "status": "pass" if ok else "fail", "value": value, "evidence": where}


def _hazards(spec, margins, summary, cert, comparisons) -> list:
    """The hazards the controller mitigates, each with its mechanism and the evidence that it works."""
    lim = spec.limits
    faults_ok = all(c.faults_equal and c.all_finite for c in comparisons if c.case != "closed loop")
    def p(k):  # a probability of the robustness run, as the page shows numbers
        return None if summary is None else _text(summary.get(k))

    out = [
        {"hazard": "excess force on the tissue",
         "mechanism": ("FORCE_LIMIT fault bit above limits.force_max = "
                       f"{lim.force_max:g} N" if lim.force_max is not None else "no limits.force_max: no force fault")
                      + ("; the command clamped to +-limits.u_max = " + f"{lim.u_max:g} m/s^2 (SATURATED)"
                         if lim.u_max is not None else "; no limits.u_max: the command is not clamped"),
         "evidence": f"p_force_limit = {p('p_force_limit')}" if summary else "no robustness run (no uncertainty block)",
         "status": "mitigated" if lim.force_max is not None and lim.u_max is not None else "attention"},
        {"hazard": "instability of the force loop",
         "mechanism": "pole placement with an active observer; the design refused unless its sampled loop is stable "
                      "with the requested poles",
         "evidence": (f"nominal phase margin {_text(margins['phase_margin_deg'])} deg, gain margin "
                      f"{_text(margins['gain_margin_db'])} dB; certify: {cert['verdict'] if cert else 'not run'}; "
                      f"p_unstable = {p('p_unstable')}"),
         "status": "mitigated" if cert and cert["verdict"] == "proved" else "attention"},
        {"hazard": "contact loss and re-contact impact",
         "mechanism": ("the contact life cycle: the loss detected, the estimate frozen, the approach at "
                       f"{spec.lifecycle.approach_velocity:g} m/s, a bumpless engage" if spec.lifecycle else
                       "none in the controller (no lifecycle section): a loss is only reported"),
         "evidence": f"p_contact_loss = {p('p_contact_loss')}" if summary else "no robustness run",
         "status": "mitigated" if spec.lifecycle else "attention"},
        {"hazard": "sensor faults (NaN, Inf, glitches)",
         "mechanism": "a non-finite input is discarded (NONFINITE_INPUT), "
                      + (f"|y| above limits.force_valid_max = {lim.force_valid_max:g} N too (IMPLAUSIBLE_INPUT), "
                         if lim.force_valid_max is not None else "no plausibility bound (limits.force_valid_max), ")
                      + "an overflow discarded (NUMERIC): the state kept, the last command returned",
         "evidence": ("hcsynth verify's fault replay (random, huge, NaN and Inf inputs, re-inits): fault bits equal "
                      "to the reference's and every command finite on every target and precision" if faults_ok else
                      "hcsynth verify's fault replay differs from the reference"),
         "status": "mitigated" if faults_ok else "attention"},
    ]
    return out


# ---------------------------------------------------------------------------------
# the page

CSS = """
body { font: 14px/1.45 -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color: #1b1b1b; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { border-bottom: 2px solid #ccc; padding-bottom: 0.2em;
       margin-top: 2em; page-break-after: avoid; }
table { border-collapse: collapse; margin: 0.6em 0; width: 100%; } td:first-child { white-space: nowrap; } th, td { border: 1px solid #ccc;
       padding: 0.25em 0.5em; text-align: left; vertical-align: top; } th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; } code, .mono { font-family: Menlo, Consolas,
       monospace; font-size: 0.92em; word-break: break-all; }
.pass { color: #0a6b2d; font-weight: bold; } .fail { color: #b00020; font-weight: bold; }
.attention { color: #9a5b00; font-weight: bold; } .mitigated { color: #0a6b2d; font-weight: bold; }
figure { margin: 1em 0; } figure svg { width: 100%; height: auto; } .summary { font-size: 1.1em; }
@media print { body { margin: 0; max-width: none; } h2 { page-break-before: auto; } figure { page-break-inside: avoid; }
       a { color: inherit; text-decoration: none; } }
"""


def _text(v) -> str:
    """A value as a reviewer reads it: numbers to 6 significant digits, mappings as k = v."""
    if isinstance(v, bool) or v is None:
        return {True: "yes", False: "no", None: "none"}[v]
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return "; ".join(f"{k} = {_text(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return str(v)


def _e(v) -> str:
    return html.escape(_text(v))


def _table(head, rows, num=()) -> str:
    out = ["<table><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td class=\"num\">{c}</td>" if i in num else f"<td>{c}</td>"
                                    for i, c in enumerate(r)) + "</tr>")
    return "\n".join(out) + "</table>"


def _svg(draw) -> str:
    """A figure drawn by one of hcsynth.cli.plots' functions into an SVG file, inline."""
    with tempfile.TemporaryDirectory(prefix="hcsynth-report-") as tmp:
        path = os.path.join(tmp, "figure.svg")
        draw(path)
        text = Path(path).read_text()
    return text[text.index("<svg"):]


def page(doc: dict, ctx: dict) -> str:
    """index.html: every section of the dossier, self-contained."""
    from .plots import design_plot, robustness_plot, simulation_plot

    d, spec, res, tr = ctx["design"], ctx["spec"], ctx["result"], ctx["trajectory"]
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>hcsynth dossier: "
             f"{_e(doc['name'])}</title><style>{CSS}</style></head><body>",
             f"<h1>Design dossier: {_e(doc['name'])}</h1>",
             f"<p class=\"summary\">Requirements: {sum(r['status'] == 'pass' for r in doc['requirements'])} of "
             f"{len(doc['requirements'])} met &mdash; <span class=\"{'pass' if doc['ok'] else 'fail'}\">"
             f"{'all pass' if doc['ok'] else 'FAILED'}</span>. Made by hcsynth {_e(doc['hcsynth_version'])} "
             f"in {doc['seconds']:.1f} s.</p>"]
    sec = {}
    sec["identity"] = (
        _table(["item", "value"], [["tool", f"hcsynth {_e(doc['hcsynth_version'])}"],
                                   ["spec file", f"<code>{_e(doc['spec_file'])}</code>"],
                                   ["spec SHA-256 (as in every generated banner)", f"<code>{_e(doc['spec_sha256'])}</code>"],
                                   ["spec file SHA-256 (its bytes)", f"<code>{_e(doc['spec_file_sha256'])}</code>"]])
        + "<p>Generated files (what <code>hcsynth generate</code> writes for each target and precision) and their "
          "SHA-256:</p>"
        + _table(["target", "precision", "file", "bytes", "SHA-256"],
                 [[_e(f["target"]), _e(f["precision"]), f"<code>{_e(f['file'])}</code>", _e(f["bytes"]),
                   f"<code>{_e(f['sha256'])}</code>"] for f in doc["generated_files"]], num=(3,)))
    t = doc["task"]
    sec["task"] = _table(["item", "value"], [
        ["design contact law", _e(t["contact"])],
        ["simulated tissue", _e(t["simulation_tissue"])],
        ["operating point", _e(f"{t['force_n']:g} N") + (f"; schedule {_e(t['schedule_n'])} N" if t["schedule_n"] else "")],
        ["robot", _e(f"Kv = {t['velocity_damping_per_s']:g} 1/s, designed delay {t['delay_samples']} samples, "
                     f"Ts = {t['sample_time_s']:g} s")],
        ["limits", _e(t["limits"])],
        ["observer", _e(t["observer"])],
        ["contact life cycle", _e(t["lifecycle"] or "none")]])
    m, dz = doc["margins"], doc["design"]
    mrows = [[_e(k), _e(m.get(k))] for k in ("stable", "spectral_radius", "phase_margin_deg", "gain_margin_db",
                                            "gain_margin_low_db", "gain_interval", "delay_margin_s",
                                            "delay_margin_samples", "modulus_margin")]
    if m.get("disk"):
        mrows.append(["disk margin (alpha, gain, phase_deg)",
                      _e([m["disk"]["alpha"], m["disk"]["gain"], m["disk"]["phase_deg"]])])
    sec["design"] = (
        _table(["quantity", "value"], [["linearization", _e({k: v for k, v in dz["linearization"].items()
                                                              if v is not None and k.endswith(("_m", "_per_m", "_n"))})],
                                       ["state feedback L", _e(dz["L"])], ["reference gain Lr", _e(dz["Lr"])],
                                       ["Kalman gain K", _e(dz["kalman_gain"])],
                                       ["closed-loop poles [rad/s]", _e(dz["closed_loop_poles_rad_s"])]])
        + "<h3>Margins (the loop broken at the plant input; each checked by the sampled loop's eigenvalues)</h3>"
        + _table(["margin", "value"], mrows)
        + "<figure>" + _svg(lambda p: design_plot(p, d)) + "<figcaption>Bode and Nyquist of the loop, closed-loop "
          "poles (hcsynth design --plot).</figcaption></figure>"
        + "<figure>" + _svg(lambda p: simulation_plot(p, d, tr, spec.simulation.tissue)) + "<figcaption>The closed "
          "loop against the simulated tissue (hcsynth simulate --plot).</figcaption></figure>")
    s = doc["robustness"]
    if s is None:
        sec["robustness"] = "<p>No uncertainty block: no robustness run.</p>"
        sec["certificate"] = "<p>No uncertainty block: nothing to certify.</p>"
    else:
        from ..robust.report import STATS
        from ..robust.summary import PROBABILITIES

        prows = [[_e(k), _e(s[k]), _e(s["confidence_95"][k])] for k in PROBABILITIES if s.get(k) is not None]
        mrows = [[_e(k)] + [_e(v[x]) for x in STATS] for k, v in s["metrics"].items()]
        w = s["worst"]
        sec["robustness"] = (
            f"<p>{_e(s['samples'])} samples (seed {_e(s['seed'])}), engine {_e(s['engine'])}.</p>"
            + _table(["probability", "value", "95 % interval"], prows)
            + _table(["metric (stable samples)", *STATS], mrows, num=(1, 2, 3, 4, 5))
            + f"<p>Worst sample (by {_e(w['by'])}): index {_e(w['index'])}: {_e(w['parameters'])}.</p>"
            + "<figure>" + _svg(lambda p: robustness_plot(p, spec, res, ctx["requirements"])) + "</figure>")
        c = doc["certify"]
        sec["certificate"] = _table(["item", "value"], [
            ["verdict", f"<span class=\"{'pass' if c['verdict'] == 'proved' else 'fail'}\">{_e(c['verdict'])}</span>"],
            ["box", _e(c["box"])],
            ["method", "<br>".join(_e(m) for m in c.get("method") or []) or "none"],
            ["counterexample", _e(c.get("counterexample"))]])
    v = doc["verify"]
    sec["verification"] = _table(["target", "precision", "case", "steps", "max |du|", "faults equal", "modes equal",
                                  "verdict"],
                                 [[_e(c["target"]), _e(c["precision"]), _e(c["case"]), _e(c["steps"]),
                                   _e(c["max_abs_diff"]), _e(c["faults_equal"]), _e(c["modes_equal"]),
                                   f"<span class=\"{'pass' if c['ok'] else 'fail'}\">{'ok' if c['ok'] else 'FAIL'}</span>"]
                                  for c in v["comparisons"]], num=(3, 4))
    mi = doc["misra"]
    sec["misra"] = (_table(["item", "value"], [["checker", _e(mi["checker"])], ["version", _e(mi["version"])],
                                               ["command", f"<code>{_e(mi['command'])}</code>"],
                                               ["findings", _e(mi["findings"] if mi["ran"] else "not run")],
                                               ["per precision", _e(mi["per_precision"])]])
                    + "".join(f"<p><b>Deviation record {_e(x['id'])}.</b> {_e(x['text'])}</p>" for x in mi["deviations"])
                    + "".join(f"<p class=\"mono\">{_e(x)}</p>" for x in mi["messages"]))
    sec["footprint"] = _table(["where", "compiler", "precision", "flash [B]", "RAM [B]", "of which state, stack [B]"],
                              [[_e(k), _e(f.get("compiler", f.get("why"))), _e(f.get("precision")),
                                _e(f.get("flash_bytes")), _e(f.get("ram_bytes")),
                                _e(f"{f.get('state_bytes')}, {f.get('stack_bytes')}" if f.get("measured") else "")]
                               for k, f in doc["footprint"].items()], num=(3, 4))
    sec["traceability"] = _table(["id", "requirement", "expression", "evidence", "value", "status"],
                                 [[_e(r["id"]), _e(r["text"]), f"<code>{_e(r['require'])}</code>", _e(r["evidence"]),
                                   _e(r["value"]), f"<span class=\"{r['status']}\">{_e(r['status'])}</span>"]
                                  for r in doc["requirements"]]) if doc["requirements"] else \
        "<p>The spec states no requirements (a <code>requirements:</code> list, or <code>--require</code>).</p>"
    sec["hazards"] = _table(["hazard", "mechanism", "evidence", "status"],
                            [[_e(h["hazard"]), _e(h["mechanism"]), _e(h["evidence"]),
                              f"<span class=\"{h['status']}\">{_e(h['status'])}</span>"] for h in doc["hazards"]])
    for k in SECTIONS:
        parts.append(f"<section id=\"{k}\"><h2>{TITLES[k]}</h2>\n{sec[k]}\n</section>")
    parts.append("</body></html>\n")
    out = "\n".join(parts)
    if re.search(r"""(?:src|href)\s*=\s*["']?(?:https?:)?//""", out):  # nothing may come from a network
        raise RuntimeError("the dossier page would load a resource from a network")
    return out
