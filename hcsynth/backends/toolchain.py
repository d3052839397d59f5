"""The host toolchain: the one lookup of the C and C++ compilers and of Eigen, the strict
flags every generated file is compiled with, and running a build command."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess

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


