"""``hcsynth check``: prove a committed generated folder current, for firmware CI.

Every file must carry an intact banner (its content hash covers banner and body), all must
come from one spec (the same spec SHA-256: a mixed set is refused), the spec (given, or the
banner's spec file found beside the folder or in the working directory) must still have that
hash, and regenerating must give the same bytes, file for file. The hash covers exactly what the
generated code is made from (:meth:`hcsynth.spec.Spec.generation_sha256`): editing the spec's
simulation or uncertainty sections (analysis only) leaves a folder current.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .backends import TARGETS, by_spec, render, survey
from .control.design import design
from .errors import HcsynthError, SpecError
from .lower.model import lower
from .lower.numeric import NUMERICS
from .spec import load_spec


@dataclass(frozen=True)
class Finding:
    file: str
    ok: bool
    reason: str


def find_spec(folder: Path, spec_file: str) -> Path | None:
    """The banner's spec file beside the folder, above it, or in the working directory."""
    for base in (folder.parent, folder.parent.parent, Path.cwd(), Path.cwd() / "examples"):
        p = base / spec_file
        if p.is_file():
            return p
    return None


def check(folder: str, spec_path: str | None = None) -> tuple[list[Finding], str | None]:
    """Findings per file, and the spec file used (None when none was found)."""
    root = Path(folder)
    if not root.is_dir():
        raise SpecError(str(root), "DIR", "no such folder" if not root.exists() else "not a folder",
                        "a folder hcsynth generate wrote")
    findings, facts = [], {}
    entries = survey(root)
    for e in entries:
        if e.kind in ("foreign", "folder"):
            findings.append(Finding(e.name, False, "not a file hcsynth generated (no banner)"))
        elif e.kind == "edited":
            findings.append(Finding(e.name, False, "edited since it was generated (its content hash, which covers "
                                                   "the banner and the body, no longer matches)"))
        else:
            facts[e.name] = e.facts
    if not facts:
        return findings or [Finding(str(root), False, "no generated files")], None
    if len(by_spec(entries)) > 1:
        return findings + [Finding(n, False, f"a mixed set: generated from another spec than its neighbours "
                                             f"(spec sha256 {f.get('spec_sha256', '?')[:12]}...)")
                           for n, f in facts.items()], None
    first = next(iter(facts.values()))
    path = Path(spec_path) if spec_path else find_spec(root, first.get("spec_file", ""))
    if path is None:
        return findings + [Finding(n, False, f"its spec file {first.get('spec_file')!r} was not found: pass SPEC")
                           for n in facts], None
    spec = load_spec(path)
    now = spec.generation_sha256()
    if now != first.get("spec_sha256"):
        return findings + [Finding(n, False, f"the spec {path} has changed since generation in what the code is made "
                                             f"from (every key but simulation and uncertainty: sha256 {now[:12]}... "
                                             f"now, {first.get('spec_sha256', '')[:12]}... then)") for n in facts], str(path)
    target = first.get("template", "").split("/", 1)[0]
    if target not in TARGETS:
        return findings + [Finding(n, False, f"an unknown template {first.get('template')!r}") for n in facts], str(path)
    if first.get("precision") not in NUMERICS:
        return findings + [Finding(n, False, f"an unknown precision {first.get('precision')!r} in its banner "
                                             f"(hcsynth writes {' or '.join(NUMERICS)})") for n in facts], str(path)
    try:
        want = render(lower(design(spec), first.get("precision")), target, spec_file=first.get("spec_file"))
    except HcsynthError as e:
        return findings + [Finding(n, False, f"cannot be regenerated: {e}") for n in facts], str(path)
    for name in sorted(set(want) | set(facts)):
        if name not in facts:
            if name not in {f.file for f in findings}:
                findings.append(Finding(name, False, "missing: generation writes it"))
            continue
        if name not in want:
            findings.append(Finding(name, False, "not part of this spec's generated set"))
            continue
        same = (root / name).read_bytes() == want[name].encode()
        findings.append(Finding(name, same, "current: byte-identical to a regeneration" if same else
                                "out of date: a regeneration differs (hcsynth changed since; regenerate)"))
    return findings, str(path)
