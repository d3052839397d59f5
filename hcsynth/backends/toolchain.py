"""The host toolchain: the one lookup of the C and C++ compilers and of Eigen, the strict
flags every generated file is compiled with, running a build command, and the host-side
shared libraries the tool builds for itself (the robustness engine, the eigenvalue solver)."""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import HcsynthError

STRICT_C = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wshadow",
            "-Wdouble-promotion"]
STRICT_CXX = ["-std=c++17", "-Wall", "-Wextra", "-Werror"]


class ToolchainError(HcsynthError):
    """No compiler or no Eigen: the machine, not the spec, lacks something (exit 2)."""


class CompileError(HcsynthError):
    def __init__(self, message: str, output: str):
        super().__init__(message)
        self.output = output


def _compiler(var: str, defaults: tuple[str, ...], what: str) -> list[str]:
    """The compiler command: $VAR split like a shell word list (``CC="gcc -m32"``), or the first of
    ``defaults`` on PATH; ToolchainError (exit 2) when it names nothing executable."""
    text = os.environ.get(var)
    if text:
        try:
            words = shlex.split(text)
        except ValueError:
            words = []
        if not words or shutil.which(words[0]) is None:
            raise ToolchainError(f"<system>: {var}: found {text!r}, not an executable on PATH; allowed: a {what} "
                                 f"command (gcc, clang, ...) or {var} unset")
        return words
    found = next((shutil.which(c) for c in defaults if shutil.which(c)), None)
    if not found:
        raise ToolchainError(f"<system>: {var}: found no {what}; allowed: {' or '.join(defaults[1:])} on PATH, "
                             f"or {var} set")
    return [found]


def c_compiler() -> list[str]:
    """The host C compiler command (the one lookup: verify, the tests and the robustness engine)."""
    return _compiler("CC", ("cc", "gcc", "clang"), "C compiler")


def cxx_compiler() -> list[str]:
    return _compiler("CXX", ("c++", "g++", "clang++"), "C++ compiler")


def eigen_include() -> str:
    for d in (os.environ.get("EIGEN3_INCLUDE_DIR"), "/usr/include/eigen3", "/usr/local/include/eigen3"):
        if d and os.path.isfile(os.path.join(d, "Eigen", "Core")):
            return d
    raise ToolchainError("<system>: EIGEN3_INCLUDE_DIR: found no Eigen headers; allowed: Debian's libeigen3-dev "
                         "(/usr/include/eigen3) or EIGEN3_INCLUDE_DIR set")


def run(cmd: list[str], cwd: str | None = None) -> str:
    """Run a build command; a failure raises CompileError with the compiler's first line."""
    try:
        p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    except OSError as e:  # not executable, vanished, ...
        raise ToolchainError(f"<system>: {cmd[0]}: found it cannot be run ({e.strerror}); allowed: a working "
                             f"compiler (CC / CXX)") from None
    if p.returncode != 0:
        first = next((ln for ln in p.stderr.splitlines() if "error" in ln), None) or \
            (p.stderr.strip().splitlines() or ["(no output)"])[0]
        raise CompileError(f"{os.path.basename(cmd[0])} failed: {first}", p.stderr)
    return p.stderr


_PROBES: dict = {}


def host_library_available() -> bool:
    """Whether the host C compiler builds a shared library this process can load (a cross
    compiler, CC="gcc -m32" or a missing compiler cannot): probed once per compiler command."""
    try:
        cc = c_compiler()
    except ToolchainError:
        return False
    key = tuple(cc)
    if key not in _PROBES:
        work = Path(tempfile.mkdtemp(prefix="hcsynth-probe-"))
        try:
            (work / "probe.c").write_text("int hcsynth_probe(void) { return 42; }\n")
            run([*cc, "-fPIC", "-shared", "probe.c", "-o", "probe.so"], cwd=str(work))
            _PROBES[key] = ctypes.CDLL(str(work / "probe.so")).hcsynth_probe() == 42
        except (ToolchainError, CompileError, OSError, AttributeError):
            _PROBES[key] = False
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return _PROBES[key]


@functools.lru_cache(maxsize=16)
def host_library(tag: str, units: tuple[tuple[str, str, tuple[str, ...]], ...], link: tuple[str, ...] = ()) -> str:
    """The path of a shared library compiled from ``units`` ((file name, source, flags), ...) and
    linked with ``link``: built once per machine, source, flags and compiler (kept under the
    temporary directory by their hash, so other processes and Dask workers find it), moved into
    place whole (concurrent builders never load half a library)."""
    cc = c_compiler()
    key = "\0".join([tag, *(f"{name}\0{text}\0{' '.join(flags)}" for name, text, flags in units), *link, *cc])
    work = Path(tempfile.gettempdir()) / f"hcsynth-{tag}-{os.getuid()}-{hashlib.sha256(key.encode()).hexdigest()[:16]}"
    lib = work / f"{tag}.so"
    if not lib.exists():
        work.mkdir(parents=True, exist_ok=True)
        tmpdir = Path(tempfile.mkdtemp(prefix="build-", dir=str(work)))
        objects = []
        for name, text, flags in units:
            (tmpdir / name).write_text(text)
            obj = Path(name).with_suffix(".o").name
            run([*cc, *flags, "-fPIC", "-c", name, "-o", obj], cwd=str(tmpdir))
            objects.append(obj)
        run([*cc, "-shared", *objects, "-o", lib.name, *link], cwd=str(tmpdir))
        os.replace(tmpdir / lib.name, lib)
        shutil.rmtree(tmpdir, ignore_errors=True)
    return str(lib)
