"""What ``hcsynth tune`` writes: the tuned spec (the input with only design knobs changed, each
change commented with its old value, under a header saying what was asked and found), the
trace of every candidate as CSV, and the JSON summary."""

from __future__ import annotations

import csv
import io
import math
import re

import yaml

from . import knobs as kn
from .search import TuneResult, statistic


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_short(x) for x in v) + "]"
    return str(v)


_KEY = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*):")


def _comment_changes(text: str, changes: dict, kept: list) -> str:
    """``text`` (a YAML dump, two spaces a level) with ``# tuned; was OLD`` after every changed key
    and ``# kept; was implied`` after each key in ``kept`` (written out only to keep its value)."""
    out, stack = [], []
    for line in text.splitlines():
        m = _KEY.match(line)
        if m:
            depth = len(m.group(1)) // 2
            stack = stack[:depth] + [m.group(2)]
            path = ".".join(stack)
            if path in changes:
                old = changes[path][0]
                line += f"  # tuned; was {_short(old) if old is not None else 'absent'}"
            elif path in kept:
                line += "  # kept; was implied"
        out.append(line)
    return "\n".join(out) + "\n"


def tuned_text(res: TuneResult, command: str) -> str:
    """The tuned spec as YAML, with its header."""
    b = res.best
    lines = [f"# tuned by: {command}",
             f"# objective: {sense(res)} {res.objective} over the uncertainty ({res.settings['samples']} common draws, "
             f"seed {res.settings['seed']})",
             "# required: " + (", ".join(r.text for r in res.requirements) or "nothing beyond a valid design"),
             f"# knobs moved: {', '.join(k.name for k in res.knobs)}"
             + (f" (not moved: {'; '.join(res.left_out)})" if res.left_out else ""),
             f"# found: candidate {b.index} of {len(res.trace)}: {res.objective} = {b.objective:.6g}"
             + "".join(f"; {k} -> {_short(v)}" for k, v in b.values.items()),
             f"# fresh draws: {res.fresh['samples']} (seed {res.fresh['seed']}): {res.objective} = "
             f"{_short(_stat(res.fresh, res.objective))}"
             + "".join(f"; {r.text} -> {_short(r.measured(res.fresh))}" for r in res.requirements),
             "# certificate: " + (f"{res.certificate['verdict']}: every frozen loop of the uncertainty box "
                                  "Schur-stable (hcsynth certify)" if res.certificate
                                  else "not asked (--require certified asks for it)")]
    body = yaml.safe_dump(res.spec.as_mapping(), sort_keys=False)
    return "\n".join(lines) + "\n" + _comment_changes(body, changed_paths(res), res.settings.get("kept", []))


def sense(res: TuneResult) -> str:
    """``minimize`` or ``maximize``: what the search did with its objective."""
    return "maximize" if res.settings.get("maximize") else "minimize"


def _stat(summary: dict, name: str):
    return statistic(name).measured(summary)


def trace_csv(res: TuneResult) -> str:
    """One row per candidate: its index, start, stage, objective, violation, feasibility, note,
    coordinates (by knob coordinate name) and every requirement's value on the common draws."""
    names = [n for k in res.knobs for n in k.names]
    reqs = [r.text for r in res.requirements if r.name != "certified"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "start", "stage", res.objective, "violation", "feasible", *names, *reqs, "note"])
    for c in res.trace:
        w.writerow([c.index, c.start, c.stage, "" if c.objective is None else repr(c.objective),
                    repr(c.violation) if math.isfinite(c.violation) else "inf", int(c.feasible),
                    *[v for _, v in kn.labels(res.knobs, c.x, precise=True)], *["" if c.values.get(r) is None else repr(c.values[r]) for r in reqs],
                    c.note])
    return buf.getvalue()


def _candidate_json(c) -> dict:
    return {"index": c.index, "start": c.start, "stage": c.stage, "objective": c.objective,
            "violation": c.violation if math.isfinite(c.violation) else None, "feasible": c.feasible,
            "values": c.values, "note": c.note}


def infeasible_text(res: TuneResult) -> str:
    """Why nothing was written: the closest candidate, what it missed and by how much, its knobs."""
    c = res.closest
    text = f"no candidate met every requirement within the budget of {len(res.trace)} candidates"
    if c is None:
        return text
    missed = [f"{r.text} (measured {_short(c.values.get(r.text))})" for r in res.requirements
              if r.text in c.values and not r.satisfied(c.values[r.text])]
    notes = f"; {c.note}" if c.note else ""
    knobs = ", ".join(f"{n} = {v}" for n, v in kn.labels(res.knobs, c.x))
    return (text + f"; the closest, candidate {c.index} ({c.stage}), missed " + (", ".join(missed) or "nothing measured")
            + notes + f"; its knobs: {knobs}")


def tune_json(res: TuneResult, written: str | None) -> dict:
    """``hcsynth tune --json`` (docs/api.md)."""
    return {"objective": res.objective, "maximize": bool(res.settings.get("maximize")), "requirements": [r.text for r in res.requirements],
            "knobs": [{"name": k.name, "coordinates": list(k.names)} for k in res.knobs], "left_out": res.left_out,
            "settings": res.settings, "evaluations": len(res.trace),
            "feasible_evaluations": sum(c.feasible for c in res.trace),
            "best": None if res.best is None else _candidate_json(res.best),
            "fresh": None if res.fresh is None else {
                "samples": res.fresh["samples"], "seed": res.fresh["seed"], res.objective: _stat(res.fresh, res.objective),
                "requirements": {r.text: r.measured(res.fresh) for r in res.requirements}},
            "certificate": None if res.certificate is None else {"verdict": res.certificate["verdict"]},
            "closest": None if res.closest is None else _candidate_json(res.closest),
            "tuned_spec": written, "elapsed_s": res.seconds}


def tune_report(name: str, res: TuneResult, written: str) -> str:
    lines = [f"{name}: tune ({sense(res)}) {res.objective} over {res.settings['samples']} common draws (seed {res.settings['seed']}): "
             f"{len(res.trace)} candidates, {sum(c.feasible for c in res.trace)} feasible, {res.seconds:.1f} s",
             f"  knobs           {', '.join(k.name for k in res.knobs)}"
             + (f" (not moved: {'; '.join(res.left_out)})" if res.left_out else ""),
             "  required        " + (", ".join(r.text for r in res.requirements) or "a valid design")]
    if res.best is None:
        lines.append("  NOT FOUND       " + infeasible_text(res))
        return "\n".join(lines)
    b = res.best
    lines.append(f"  found           candidate {b.index}: {res.objective} = {_short(b.objective)} on the common draws")
    lines.append(f"  fresh draws     {res.fresh['samples']} (seed {res.fresh['seed']}): {res.objective} = "
                 f"{_short(_stat(res.fresh, res.objective))}"
                 + "".join(f"; {r.text}: {_short(r.measured(res.fresh))}" for r in res.requirements))
    if res.certificate is not None:
        lines.append(f"  certificate     {res.certificate['verdict']}")
    for path, (old, new) in changed_paths(res).items():
        lines.append(f"  {path:<15} {_short(old)} -> {_short(new)}")
    lines.append(f"  written         {written}")
    return "\n".join(lines)


def changed_paths(res: TuneResult) -> dict:
    """The keys the winner changed, {path: (old, new)}."""
    return res.settings.get("changed", {})
