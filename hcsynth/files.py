"""Writing files so that nothing is ever half-written: a temporary, then a rename.

One file (:func:`atomic_path`, :func:`write_text`) or a whole folder of them
(:func:`write_folder`) goes through the same steps.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import SpecError


def _write(path, text: str) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _mode_for(path: str, default: int) -> int:
    """The mode a file written to ``path`` gets: the one it has if it exists (a replaced file
    keeps its mode), else ``default`` under the user's umask."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        return default & ~_umask()


@contextmanager
def atomic_path(path: str):
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On any error the temporary file is removed and ``path`` is left as it was.
    """
    path = os.path.abspath(path)
    folder = os.path.dirname(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".hcsynth-", suffix=os.path.splitext(path)[1], dir=folder)
    except OSError as e:
        raise SpecError(path, "<output>", f"a path that cannot be written ({e.strerror})",
                        "a file in an existing, writable folder") from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _mode_for(path, 0o666))  # mkstemp made it 0600: honour the umask
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        _write(tmp, text)


def write_folder(out_dir: str, files: dict[str, str], _fail_after: int | None = None) -> list[str]:
    """Write ``files`` ({name: text}) into ``out_dir`` without ever leaving it half-written.

    The files go into a temporary folder beside ``out_dir`` first. A new ``out_dir`` is
    then that folder, renamed; an existing one gets each file moved in by ``os.replace``.
    ``_fail_after`` simulates a failure after that many files (tests only).
    """
    out = Path(out_dir)
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SpecError(str(out), "-o", f"a folder that cannot be created ({e.strerror})",
                        "a writable path") from None
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.hcsynth-", dir=str(parent)))
    try:
        for k, (fname, text) in enumerate(sorted(files.items())):
            if _fail_after is not None and k >= _fail_after:
                raise OSError("simulated failure half-way through generation")
            _write(tmp / fname, text)
            os.chmod(tmp / fname, _mode_for(str(out / fname), 0o666))
        if not out.exists():
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp made it 0700
            os.replace(tmp, out)
        else:
            for fname in sorted(files):
                os.replace(tmp / fname, out / fname)
        return [str(out / f) for f in sorted(files)]
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
