"""Backends: each prints (or evaluates) the one controller model.

A printed backend is a folder with one target object: its ``name``, the ``files`` it
writes (output name, template), the template ``context`` (its storage names and the step
printed by :func:`hcsynth.backends.cfamily.step_context`), and ``build_shared`` (its build
command for the host, which ``verify`` runs); its templates sit under ``templates/<name>/``,
or in the folder the target names as ``template_folder`` (searched first, the shared
``templates/`` after it: ``common/step.j2`` and ``banner.j2``). :func:`register` (one line)
makes it a ``--target`` of ``generate``, ``verify`` and ``check`` (docs/extending.md). The
Python backend (:mod:`hcsynth.backends.python`) evaluates the same model.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from types import MappingProxyType

from .c import CTarget
from .eigen import EigenTarget
from .cfamily import edited, read_banner, render as _render
from ..errors import SpecError
from ..files import write_folder

_TARGETS: dict = {}
#: every registered printed target by name (a read-only view; :func:`register` adds to it)
TARGETS = MappingProxyType(_TARGETS)


def register(target):
    """Make ``target`` a printed backend of every command (see the module docstring)."""
    for attr in ("name", "files", "context", "build_shared"):
        if not hasattr(target, attr):
            raise TypeError(f"a target has {attr} (docs/extending.md); {type(target).__name__} has not")
    if not str(target.name).isidentifier() or target.name in _TARGETS or target.name == "all":
        raise ValueError(f"target {target.name!r}: a new identifier (registered: {', '.join(_TARGETS)})")
    _TARGETS[target.name] = target
    return target


register(CTarget())
register(EigenTarget())
MAX_GENERATED_BYTES = 16 * 2**20  # larger files in an output folder are not hcsynth's
KEPT = (".gitkeep", ".gitignore", ".gitattributes")  # with README*: may sit beside generated files


def render(model, target: str = "c", spec_file: str | None = None) -> dict[str, str]:
    """The files of ``target`` for a lowered ``model``: {file name: text}. Nothing is written."""
    try:
        tgt = TARGETS[target]
    except KeyError:
        raise ValueError(f"target {target!r}: allowed {', '.join(TARGETS)}") from None
    return _render(tgt, model, spec_file or os.path.basename(model.design.spec.source))


@dataclass(frozen=True)
class Entry:
    """One entry of an output folder: ``kind`` is "generated" (intact banner; ``facts`` holds
    it), "edited" (banner, but its content hash no longer matches), "foreign" (no banner, or
    not a regular file) or "folder"."""

    name: str
    kind: str
    facts: dict


def read_generated(p) -> str | None:
    """The text of ``p`` if it is a regular file (never followed through a link) of at most
    MAX_GENERATED_BYTES in UTF-8, else None: a FIFO or a link to /dev/zero in the folder must
    not block or exhaust memory."""
    import stat

    st = os.lstat(p)
    if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_GENERATED_BYTES:
        return None
    try:
        with open(p, "rb") as f:
            return f.read(MAX_GENERATED_BYTES).decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def survey(folder) -> list[Entry]:
    """Every entry of ``folder`` but its markers (KEPT) and READMEs, by name, classified."""
    import stat
    from pathlib import Path

    out = []
    for p in sorted(Path(folder).iterdir()):
        if p.name in KEPT or p.name.lower().startswith("readme"):
            continue  # a folder's own markers and notes stay, untouched
        if stat.S_ISDIR(os.lstat(p).st_mode):
            out.append(Entry(p.name, "folder", {}))
            continue
        text = read_generated(p)
        state = None if text is None else edited(text)
        kind = "foreign" if state is None else "edited" if state else "generated"
        out.append(Entry(p.name, kind, read_banner(text) if kind == "generated" else {}))
    return out


def by_spec(entries: list[Entry]) -> dict[str, list[str]]:
    """The generated files grouped by their banner's spec SHA-256: more than one group is a
    mixed set."""
    groups: dict[str, list[str]] = {}
    for e in entries:
        if e.kind == "generated":
            groups.setdefault(e.facts.get("spec_sha256", "?"), []).append(e.name)
    return groups


def write(files: dict[str, str], out_dir: str, force: bool = False, _fail_after: int | None = None) -> list[str]:
    """Write rendered files into ``out_dir`` (atomically, :func:`hcsynth.files.write_folder`).

    Unless ``force``, refuse a folder that holds files hcsynth did not write, generated
    files edited since (their banner hash no longer matches) or a mixed set (files generated
    from different specs, as a run killed half-way on a system without an atomic folder swap
    leaves). Always refuse a folder in which a file to be written is a sub-folder or other
    non-file.
    """
    from pathlib import Path

    out = Path(out_dir)
    try:
        exists, is_dir = out.exists(), out.is_dir()
    except OSError as e:  # a name the file system refuses (too long, ...)
        raise SpecError(str(out)[:80], "-o", f"a path the file system refuses ({e.strerror})",
                        "a folder path of at most 255 characters a component") from None
    if exists and not is_dir:
        raise SpecError(str(out), "-o", "a file, not a folder", "a folder to generate into")
    return write_folder(str(out), files, check=lambda o: _refuse_unsafe(o, files, force), _fail_after=_fail_after)


def _refuse_unsafe(out, files: dict[str, str], force: bool) -> None:
    """Raise SpecError for a folder :func:`write` must not write into (run under its lock)."""
    import stat

    if out.is_dir():
        for fname in sorted(files):
            try:
                st = os.lstat(out / fname)
            except FileNotFoundError:
                continue
            if not stat.S_ISREG(st.st_mode):
                raise SpecError(str(out / fname), "-o", "a folder or other non-file where a generated file goes",
                                "a regular file, or nothing, by that name")
    if out.is_dir() and not force:
        entries = survey(out)
        foreign = [e.name + ("/" if e.kind == "folder" else "") for e in entries if e.kind in ("foreign", "folder")]
        changed = [e.name for e in entries if e.kind == "edited"]
        specs = by_spec(entries)
        mixed = " vs ".join(", ".join(names) for names in specs.values()) if len(specs) > 1 else ""
        if foreign or changed or mixed:
            what = "; ".join(x for x in (
                f"files hcsynth did not write: {', '.join(foreign)}" if foreign else "",
                f"generated files edited by hand: {', '.join(changed)}" if changed else "",
                f"a mixed set generated from different specs: {mixed}" if mixed else "") if x)
            raise SpecError(str(out), "-o", what, "a folder holding only unedited hcsynth output (or --force)")


__all__ = ["TARGETS", "Entry", "register", "by_spec", "edited", "read_generated", "render", "survey", "write"]
