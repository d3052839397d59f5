"""Compile the generated controller and prove it equal to the Python reference.

The generated sources are compiled (C under the strict warning flags) into a shared
library and loaded with ctypes, so the compiled step runs inside the same closed
loop as the Python reference. Two cases are compared:

- the spec's closed-loop simulation, the compiled controller in the loop;
- a replay of random, huge, NaN and Inf inputs, with re-initializations: commands,
  active states and fault bits, sample by sample.

The C target performs the reference's arithmetic in the same order, so it agrees to
the last bit; the Eigen target orders its sums differently and agrees to rounding.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import codegen
from .errors import HcsynthError
from .step import ReferenceController

STRICT_C = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wshadow",
            "-Wdouble-promotion"]
STRICT_CXX = ["-std=c++17", "-Wall", "-Wextra", "-Werror"]
REINIT = -1e300  # an r of this value re-initializes the controller with y (fault replay)
# max |u - u_ref| relative to the command range. The C target performs the reference's
# arithmetic in its order and agrees exactly; the Eigen target sums in Eigen's order, and
# in float the most rounding-sensitive slow designs (elastic, p = 2) drift by ~1.3e-4 of the
# command range from any differently ordered float evaluation, the double one included.
TOLERANCE = {("c", "double"): 1e-12, ("c", "float"): 1e-4, ("eigen", "double"): 1e-12, ("eigen", "float"): 1e-3}


class ToolchainError(HcsynthError):
    """No compiler or no Eigen: the machine, not the spec, lacks something (exit 2)."""


class CompileError(HcsynthError):
    def __init__(self, message: str, output: str):
        super().__init__(message)
        self.output = output


def c_compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise ToolchainError("<system>: CC: found no C compiler; allowed: gcc or clang on PATH, or CC set")
    return cc


def cxx_compiler() -> str:
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    if not cxx:
        raise ToolchainError("<system>: CXX: found no C++ compiler; allowed: g++ or clang++ on PATH, or CXX set")
    return cxx


def eigen_include() -> str:
    for d in (os.environ.get("EIGEN3_INCLUDE_DIR"), "/usr/include/eigen3", "/usr/local/include/eigen3"):
        if d and os.path.isfile(os.path.join(d, "Eigen", "Core")):
            return d
    raise ToolchainError("<system>: EIGEN3_INCLUDE_DIR: found no Eigen headers; allowed: Debian's libeigen3-dev "
                         "(/usr/include/eigen3) or EIGEN3_INCLUDE_DIR set")


def run(cmd: list[str], cwd: str | None = None) -> str:
    """Run a build command; a failure raises CompileError with the compiler's first line."""
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        first = next((ln for ln in p.stderr.splitlines() if "error" in ln), None) or \
            (p.stderr.strip().splitlines() or ["(no output)"])[0]
        raise CompileError(f"{os.path.basename(cmd[0])} failed: {first}", p.stderr)
    return p.stderr


def write_sources(d, target: str, precision: str, workdir: str) -> list[str]:
    files = codegen.render(d, target, precision)
    for name, text in files.items():
        Path(workdir, name).write_text(text)
    return sorted(files)


def build_shared(d, target: str, precision: str, workdir: str, compiler: str | None = None,
                 flags: tuple[str, ...] = ("-O2",)) -> str:
    """Generate ``target`` into ``workdir`` and build a shared library of it; return its path."""
    write_sources(d, target, precision, workdir)
    name = d.spec.name
    lib = str(Path(workdir, f"lib{name}_{target}_{precision}.so"))
    if target == "c":
        cc = compiler or c_compiler()
        run([cc, *STRICT_C, *flags, "-fPIC", "-c", f"{name}.c", "-o", f"{name}.o"], cwd=workdir)
        run([cc, "-shared", f"{name}.o", "-o", lib], cwd=workdir)
    elif target == "eigen":
        ctx = codegen.context(d, precision, os.path.basename(d.spec.source))
        Path(workdir, f"{name}_shim.cpp").write_text(codegen.environment().get_template("eigen/shim.cpp.j2")
                                                     .render(**ctx))
        cxx = compiler or cxx_compiler()
        run([cxx, *STRICT_CXX, *flags, "-fPIC", "-shared", "-fvisibility=hidden", "-fvisibility-inlines-hidden",
             "-isystem", eigen_include(), f"{name}_shim.cpp",
             "-o", lib], cwd=workdir)
    else:
        raise ValueError(target)
    return lib


class CompiledController:
    """A compiled controller driven through ctypes, with the ReferenceController interface."""

    def __init__(self, lib_path: str, prefix: str, precision: str):
        self._lib = ctypes.CDLL(lib_path)
        real = ctypes.c_float if precision == "float" else ctypes.c_double
        self._np = np.float32 if precision == "float" else float
        self._init = getattr(self._lib, f"{prefix}_init")
        self._init.argtypes, self._init.restype = [ctypes.c_void_p, real], None
        self._step = getattr(self._lib, f"{prefix}_step")
        self._step.argtypes, self._step.restype = [ctypes.c_void_p, real, real], real
        self._faults = getattr(self._lib, f"{prefix}_faults")
        self._faults.argtypes, self._faults.restype = [ctypes.c_void_p], ctypes.c_uint
        self._p = getattr(self._lib, f"{prefix}_active_state")
        self._p.argtypes, self._p.restype = [ctypes.c_void_p], real
        self._mem = ctypes.create_string_buffer(4096)  # larger than any state struct, suitably aligned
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


def drive(ctrl, y0: float, pairs: np.ndarray):
    """Feed (y, r) pairs to a controller: (u, p, faults) per sample; r == REINIT re-inits with y."""
    ctrl.init(y0)
    n = len(pairs)
    u, p, f = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
    with np.errstate(all="ignore"):
        for k, (y, r) in enumerate(pairs):
            if r == REINIT:
                ctrl.init(y)
                u[k] = 0.0
            else:
                u[k] = float(ctrl.step(y, r))
            p[k] = ctrl.active_state
            f[k] = ctrl.faults
    return u, p, f


def fault_inputs(d, steps: int = 10000, seed: int = 1) -> tuple[float, np.ndarray]:
    """Random, huge, NaN and Inf inputs, stretches of normal operation, and re-inits."""
    rng = np.random.default_rng(seed)
    F = d.spec.force
    y = F * (1 + 0.2 * rng.standard_normal(steps))
    r = np.full(steps, F)
    kinds = rng.integers(0, 12, steps)
    specials = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e38, 3e38, -5e37, 1e20, 0.0, -F])
    for kind, arr in ((0, y), (1, r)):
        sel = kinds == kind
        arr[sel] = specials[rng.integers(0, len(specials), sel.sum())]
    sel = kinds == 2
    y[sel] = rng.uniform(-1e3, 1e3, sel.sum())
    sel = kinds == 3
    r[sel] = rng.uniform(0.0, 50.0, sel.sum())
    reinit = rng.random(steps) < 0.002
    r[reinit] = REINIT
    y[reinit] = np.where(rng.random(reinit.sum()) < 0.3, np.nan, F * rng.random(reinit.sum()))
    return F * 0.1, np.column_stack([y, r])


@dataclass(frozen=True)
class Comparison:
    case: str
    target: str
    precision: str
    steps: int
    max_abs_diff: float  # max |u - u_ref|
    max_rel_diff: float  # ... relative to the command range max |u_ref|
    faults_equal: bool
    all_finite: bool
    tolerance: float

    @property
    def ok(self) -> bool:
        return self.max_rel_diff <= self.tolerance and self.faults_equal and self.all_finite


def compare(case: str, target: str, precision: str, ref, got) -> Comparison:
    (u0, _, f0), (u1, _, f1) = ref, got
    scale = max(float(np.max(np.abs(u0))), 1e-300)
    diff = float(np.max(np.abs(u1 - u0))) if len(u0) else 0.0
    return Comparison(case=case, target=target, precision=precision, steps=len(u0), max_abs_diff=diff,
                      max_rel_diff=diff / scale, faults_equal=bool(np.array_equal(f0, f1)),
                      all_finite=bool(np.all(np.isfinite(u1))), tolerance=TOLERANCE[(target, precision)])


def verify(d, targets=("c",), precision: str | None = None, progress=None) -> list[Comparison]:
    """Generate, compile and run each target; compare with the Python reference."""
    from .simulate import simulate

    precision = precision or d.spec.precision
    say = progress or (lambda _msg: None)
    say(f"Python reference: closed loop and fault replay ({precision})")
    ref_loop = simulate(d, precision=precision)
    y0, pairs = fault_inputs(d)
    ref_faults = drive(ReferenceController(d, precision), y0, pairs)
    results = []
    with tempfile.TemporaryDirectory(prefix="hcsynth-verify-") as work:
        for target in targets:
            say(f"compiling the {target} target ({precision})")
            lib = build_shared(d, target, precision, work)
            ctrl = CompiledController(lib, d.spec.name, precision)
            say(f"{target}: {len(ref_loop.t)} closed-loop samples")
            loop = simulate(d, precision=precision, controller=ctrl)
            results.append(compare("closed loop", target, precision, (ref_loop.u, ref_loop.p, ref_loop.faults),
                                   (loop.u, loop.p, loop.faults)))
            say(f"{target}: {len(pairs)} samples of faults and random inputs")
            results.append(compare("faults and random inputs", target, precision, ref_faults,
                                   drive(ctrl, y0, pairs)))
    return results
