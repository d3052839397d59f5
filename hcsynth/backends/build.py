"""Compiling a printed backend for the host, and driving it through ctypes.

The compiled controller has the Python controller's interface (``init``, ``step``,
``faults``, ``active_state``), so verify, the simulation and the tests run it in the
same closed loops.
"""

from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import subprocess
from pathlib import Path

from ..errors import HcsynthError
from .cfamily import environment
from . import render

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


def write_sources(model, target: str, workdir: str) -> list[str]:
    """Render ``target`` for ``model`` into ``workdir``; the file names."""
    files = render(model, target)
    for name, text in files.items():
        Path(workdir, name).write_text(text)
    return sorted(files)


def build_shared(model, target: str, workdir: str, compiler: str | None = None,
                 flags: tuple[str, ...] = ("-O2",)) -> str:
    """Generate ``target`` for ``model`` into ``workdir`` and build a shared library of it."""
    write_sources(model, target, workdir)
    name = model.name
    lib = str(Path(workdir, f"lib{name}_{target}_{model.numeric.name}.so"))
    if target == "c":
        cc = [compiler] if compiler else c_compiler()
        run([*cc, *STRICT_C, *flags, "-fPIC", "-c", f"{name}.c", "-o", f"{name}.o"], cwd=workdir)
        run([*cc, "-shared", f"{name}.o", "-o", lib], cwd=workdir)
    elif target == "eigen":
        Path(workdir, f"{name}_shim.cpp").write_text(environment().get_template("eigen/shim.cpp.j2")
                                                     .render(prefix=name))
        cxx = [compiler] if compiler else cxx_compiler()
        run([*cxx, *STRICT_CXX, *flags, "-fPIC", "-shared", "-fvisibility=hidden", "-fvisibility-inlines-hidden",
             "-isystem", eigen_include(), f"{name}_shim.cpp",
             "-o", lib], cwd=workdir)
    else:
        raise ValueError(target)
    return lib


class CompiledController:
    """A compiled controller driven through ctypes, with the PythonController interface."""

    def __init__(self, lib_path: str, model):
        try:
            self._lib = ctypes.CDLL(lib_path)
        except OSError as e:  # built for another machine (a cross compiler, -m32)
            raise ToolchainError(f"<system>: CC: the controller built with the configured compiler cannot be "
                                 f"loaded here ({e}); allowed: a host compiler (CC / CXX)") from None
        prefix = model.name
        real = model.numeric.ctype
        self._np = model.numeric.scalar
        self._init = getattr(self._lib, f"{prefix}_init")
        self._init.argtypes, self._init.restype = [ctypes.c_void_p, real], None
        self._step = getattr(self._lib, f"{prefix}_step")
        self._step.argtypes, self._step.restype = [ctypes.c_void_p, real, real], real
        self._faults = getattr(self._lib, f"{prefix}_faults")
        self._faults.argtypes, self._faults.restype = [ctypes.c_void_p], ctypes.c_uint
        self._p = getattr(self._lib, f"{prefix}_active_state")
        self._p.argtypes, self._p.restype = [ctypes.c_void_p], real
        size = getattr(self._lib, f"{prefix}_state_size")  # the generated code says how large its state is
        size.argtypes, size.restype = [], ctypes.c_size_t
        self.state_size = int(size())
        self._mem = ctypes.create_string_buffer(self.state_size)  # malloc'ed: aligned for any type
        self.u = self._np(0.0)

    def init(self, y0: float) -> None:
        self._init(self._mem, float(y0))
        self.u = self._np(0.0)

    def step(self, y: float, r: float):
        self.u = self._np(self._step(self._mem, float(y), float(r)))
        return self.u

    @property
    def faults(self) -> int:
        return int(self._faults(self._mem))

    @property
    def active_state(self) -> float:
        return float(self._p(self._mem))


