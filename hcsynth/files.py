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
    check_writable(path, "<output>")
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


def check_writable(path: str, flag: str) -> None:
    """Refuse, before any work is done, an output path that :func:`atomic_path` could not write:
    a folder, a file in a missing or read-only folder, a name the file system refuses."""
    full = os.path.abspath(path)
    folder = os.path.dirname(full)
    try:
        is_dir, folder_ok = os.path.isdir(full), os.path.isdir(folder)
        os.stat(folder) if folder_ok else None
    except OSError as e:
        raise SpecError(path, flag, f"a path that cannot be written ({e.strerror})",
                        "a file in an existing, writable folder") from None
    if is_dir:
        raise SpecError(path, flag, "a folder, not a file", "a file path (a folder is never replaced)")
    if not folder_ok:
        raise SpecError(path, flag, "a file in a folder that does not exist", "a file in an existing, writable folder")
    if len(os.path.basename(full).encode()) > 250:
        raise SpecError(path[:80], flag, "a file name longer than the file system allows",
                        "a file name of at most 250 bytes")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SpecError(path, flag, "a file in a folder that cannot be written", "a file in a writable folder")


def check_folder_writable(path: str, flag: str) -> None:
    """Refuse, before any work is done, an output folder :func:`write_folder` could not write: a
    file, a folder in a missing or read-only parent, a read-only folder."""
    full = os.path.abspath(path)
    if os.path.exists(full) and not os.path.isdir(full):
        raise SpecError(path, flag, "a file, not a folder", "a folder to write into")
    where = full
    while not os.path.exists(where) and os.path.dirname(where) != where:  # missing folders are made
        where = os.path.dirname(where)
    if not os.path.isdir(where):
        raise SpecError(path, flag, "a folder below a file", "a folder whose parents are folders")
    if not os.access(where, os.W_OK | os.X_OK):
        raise SpecError(path, flag, "a folder that cannot be written", "a writable folder")


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        _write(tmp, text)


_RENAME_EXCHANGE = 2  # renameat2(2) flag: swap two paths in one step
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap folders ``a`` and ``b`` in one atomic step (Linux renameat2); False where the
    system or the file system cannot."""
    import ctypes

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn(_AT_FDCWD, os.fsencode(str(a)), _AT_FDCWD, os.fsencode(str(b)), _RENAME_EXCHANGE) == 0


@contextmanager
def _locked(folder: Path):
    """Hold an exclusive lock on ``folder`` (flock on the folder itself: no lock file left
    behind), so concurrent runs writing beside each other take turns."""
    import fcntl

    fd = os.open(str(folder), os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def write_folder(out_dir: str, files: dict[str, str], check=None, _fail_after: int | None = None) -> list[str]:
    """Write ``files`` ({name: text}) into ``out_dir`` as one set: never half-written, never
    mixed with an earlier set.

    The files go into a temporary folder beside ``out_dir`` first. A new ``out_dir`` is then
    that folder, renamed. An existing one is swapped with it in one atomic step (the other
    regular files it holds are hard-linked into the new folder first, so they stay); where
    the system cannot swap, or the folder holds sub-folders or links, each file is moved in
    by ``os.replace``. Runs into one parent folder take turns under a lock, and temporary
    folders an earlier, killed run left behind are removed. ``check(out)``, if given, runs
    under the lock first (it may refuse the folder by raising). ``_fail_after`` simulates a
    failure after that many files (tests only).
    """
    shown = Path(out_dir)
    if os.path.islink(shown) and not shown.exists():
        raise SpecError(str(shown), "-o", "a dangling symbolic link", "a folder, a link to one, or a new path")
    out = shown.resolve()  # a link to a folder: write into the folder it names, keep the link
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SpecError(str(out), "-o", f"a folder that cannot be created ({e.strerror})",
                        "a writable path") from None
    prefix = f".{out.name}.hcsynth-"
    with _locked(parent):
        if check is not None:
            check(out)
        for stale in parent.glob(prefix + "*"):  # a killed run's leftovers: nobody else holds the lock
            if stale.is_dir() and not stale.is_symlink():
                shutil.rmtree(stale, ignore_errors=True)
        try:
            tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=str(parent)))
        except OSError as e:
            raise SpecError(str(shown), "-o", f"a folder whose parent cannot be written ({e.strerror or e})",
                            "a folder in a writable place") from None
        try:
            for k, (fname, text) in enumerate(sorted(files.items())):
                if _fail_after is not None and k >= _fail_after:
                    raise _Simulated("simulated failure half-way through generation")
                _write(tmp / fname, text)
                os.chmod(tmp / fname, _mode_for(str(out / fname), 0o666))
            if not out.exists():
                os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp made it 0700
                os.replace(tmp, out)
            elif not _swap_in(tmp, out, files):
                for fname in sorted(files):
                    os.replace(tmp / fname, out / fname)
            return [str(shown / f) for f in sorted(files)]
        except _Simulated:
            raise
        except OSError as e:  # nothing of the new set is in place: the folder is as it was
            raise SpecError(str(shown), "-o", f"a folder that cannot be written ({e.strerror or e})",
                            "a folder you can write into") from None
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)


class _Simulated(OSError):
    """The failure ``_fail_after`` simulates (tests): passed on as it is."""


def _swap_in(tmp: Path, out: Path, files: dict[str, str]) -> bool:
    """Carry ``out``'s other regular files into ``tmp`` by hard link and swap the two
    folders; False (nothing changed in ``out``) where that cannot be done."""
    import stat

    extras = []
    for p in out.iterdir():
        if p.name in files:
            continue
        if not stat.S_ISREG(os.lstat(p).st_mode):
            return False  # sub-folders, links, FIFOs: left where they are, files moved in one by one
        extras.append(p.name)
    try:
        for name in extras:
            os.link(out / name, tmp / name)
        os.chmod(tmp, os.stat(out).st_mode & 0o7777)
    except OSError:
        return False
    return _exchange(tmp, out)  # tmp now holds the old set; the caller removes it
