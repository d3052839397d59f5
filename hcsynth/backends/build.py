"""Compiling a printed backend for the host (each target's own build command), and driving
it through ctypes.

The compiled controller has the Python controller's interface (``init``, ``step``,
``faults``, ``active_state``), so verify, the simulation and the tests run it in the
same closed loops.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from ..lower.lifecycle import MODE
from . import TARGETS, render
from .toolchain import ToolchainError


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
    lib = str(Path(workdir, f"lib{model.name}_{target}_{model.numeric.name}.so"))
    TARGETS[target].build_shared(model, workdir, lib, compiler, flags)  # the target's own build command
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
        self.lifecycle = model.lifecycle is not None
        if self.lifecycle:  # hcsynth.lower.lifecycle: the mode, the modes entered, the hand-over
            self._mode = getattr(self._lib, f"{prefix}_mode")
            self._entered = getattr(self._lib, f"{prefix}_modes_entered")
            for f in (self._mode, self._entered):
                f.argtypes, f.restype = [ctypes.c_void_p], ctypes.c_uint
            self._engage = getattr(self._lib, f"{prefix}_engage")
            self._engage.argtypes, self._engage.restype = [ctypes.c_void_p, real, real], None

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

    @property
    def mode(self) -> int:
        """The mode bit (hcsynth.lower.lifecycle.MODES); CONTACT without a life cycle."""
        return int(self._mode(self._mem)) if self.lifecycle else MODE["CONTACT"]

    @property
    def entered(self) -> int:
        return int(self._entered(self._mem)) if self.lifecycle else 0

    def engage(self, y: float, u_now: float) -> None:
        self._engage(self._mem, float(y), float(u_now))
