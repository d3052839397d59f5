"""The generated C under cppcheck's MISRA C:2012 addon: the one way hcsynth runs the check (the
dossier, the tests), with the deviation records the generated header carries.

The check is cppcheck with ``--addon=misra --std=c99 --inline-suppr``: the only suppressions are
those written beside the code, each under a deviation record of the header (``MISRA C:2012
deviation record D<n>``); a finding is any line cppcheck reports.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from . import render

_RECORD = re.compile(r"/\* (MISRA C:2012 deviation record (D\d+)\. .*?) \*/", re.S)


def cppcheck() -> str | None:
    return shutil.which("cppcheck")


def cppcheck_version(tool: str) -> str:
    p = subprocess.run([tool, "--version"], capture_output=True, text=True, timeout=60)
    return p.stdout.strip() or p.stderr.strip()


def deviation_records(header: str) -> list[dict]:
    """The deviation records of a generated header: [{"id", "text"}] (the comment, unwrapped)."""
    return [{"id": m.group(2), "text": " ".join(w.strip().lstrip("*").strip() for w in m.group(1).splitlines()).strip()}
            for m in _RECORD.finditer(header)]


def check_folder(folder: Path, tool: str, timeout: float = 300) -> list[str]:
    """cppcheck's MISRA findings on every .c of ``folder`` (empty: clean)."""
    p = subprocess.run([tool, "--addon=misra", "--std=c99", "--inline-suppr", "--quiet", "--error-exitcode=1",
                        *sorted(str(f) for f in folder.glob("*.c"))], cwd=folder, capture_output=True, text=True,
                       timeout=timeout)
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()]
    if p.returncode != 0 and not lines:
        lines = [f"cppcheck exited {p.returncode} without a message"]
    return lines


def misra(models) -> dict:
    """The MISRA check of each lowered controller's C (e.g. both precisions): {"ran", "checker",
    "version", "command", "findings" (count), "messages", "per_precision", "deviations"}; ``ran`` False
    when cppcheck is missing."""
    tool = cppcheck()
    out = {"ran": tool is not None, "checker": "cppcheck --addon=misra (MISRA C:2012)",
           "command": "cppcheck --addon=misra --std=c99 --inline-suppr --quiet --error-exitcode=1 <name>.c",
           "version": cppcheck_version(tool) if tool else None, "findings": None, "messages": [],
           "per_precision": {}, "deviations": []}
    if tool is None:
        return out
    total = 0
    for model in models:
        with tempfile.TemporaryDirectory(prefix="hcsynth-misra-") as tmp:
            work = Path(tmp)
            files = render(model, "c")
            for name, text in files.items():
                (work / name).write_text(text)
            found = check_folder(work, tool)
            out["deviations"] = deviation_records(files[f"{model.name}.h"])
        out["per_precision"][model.numeric.name] = len(found)
        out["messages"] += [f"{model.numeric.name}: {m}" for m in found]
        total += len(found)
    out["findings"] = total
    return out
