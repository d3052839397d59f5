"""Backends: each prints (or evaluates) the one controller model.

A printed backend is a folder with a small target class (its files and template
context) and its templates under ``templates/<name>/``; registering it in
:data:`TARGETS` is all that adding one takes. The Python backend
(:mod:`hcsynth.backends.python`) evaluates the same model.
"""

from __future__ import annotations

import os

from .c import CTarget
from .eigen import EigenTarget
from .cfamily import edited, render as _render

TARGETS = {t.name: t for t in (CTarget(), EigenTarget())}
MAX_GENERATED_BYTES = 16 * 2**20  # larger files in an output folder are not hcsynth's
KEPT = (".gitkeep", ".gitignore", ".gitattributes")  # with README*: may sit beside generated files


def render(model, target: str = "c", spec_file: str | None = None) -> dict[str, str]:
    """The files of ``target`` for a lowered ``model``: {file name: text}. Nothing is written."""
    try:
        tgt = TARGETS[target]
    except KeyError:
        raise ValueError(f"target {target!r}: allowed {', '.join(TARGETS)}") from None
    return _render(tgt, model, spec_file or os.path.basename(model.design.spec.source))


def write(files: dict[str, str], out_dir: str, force: bool = False, _fail_after: int | None = None) -> list[str]:
    """Write rendered files into ``out_dir`` (atomically, :func:`hcsynth.files.write_folder`).

    Unless ``force``, refuse a folder that holds files hcsynth did not write or generated
    files edited since (their banner hash no longer matches).
    """
    from pathlib import Path

    from ..errors import SpecError
    from ..files import write_folder

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SpecError(str(out), "-o", "a file, not a folder", "a folder to generate into")
    if out.is_dir() and not force:
        foreign, changed = [], []
        import stat

        for p in sorted(out.iterdir()):
            if p.name in KEPT or p.name.lower().startswith("readme"):
                continue  # a folder's own markers and notes stay, untouched
            st = os.lstat(p)
            if stat.S_ISDIR(st.st_mode):
                foreign.append(p.name + "/")
                continue
            # only regular files, never followed through a link, read up to a size limit: a FIFO
            # or a link to /dev/zero in the folder must not block or exhaust memory
            if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_GENERATED_BYTES:
                foreign.append(p.name)
                continue
            try:
                with open(p, "rb") as f:
                    state = edited(f.read(MAX_GENERATED_BYTES).decode("utf-8"))
            except (OSError, UnicodeDecodeError):
                state = None
            if state is None:
                foreign.append(p.name)
            elif state:
                changed.append(p.name)
        if foreign or changed:
            what = "; ".join(x for x in (
                f"files hcsynth did not write: {', '.join(foreign)}" if foreign else "",
                f"generated files edited by hand: {', '.join(changed)}" if changed else "") if x)
            raise SpecError(str(out), "-o", what, "a folder holding only unedited hcsynth output (or --force)")
    return write_folder(str(out), files, _fail_after=_fail_after)


__all__ = ["TARGETS", "render", "edited", "write"]
