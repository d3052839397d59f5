"""The eigenvalues of many drawn loops' closed-loop matrices, for their linear analysis
(docs/method.md, "Margins": the eigenvalues are the judge).

numpy's batched ``eigvals`` calls LAPACK's general driver once per matrix, and for the 5 x 5
to 12 x 12 closed loops here most of its time is the per-call work of LAPACK's routines and of
the BLAS calls they make on vectors of a few elements (calling the same routines directly
saves ~10 %). A compiled Francis double-shift QR (templates/engine/eigenvalues.c: LAPACK's
DLAHQR deflation, shifts and exceptional shifts, after balancing and a Householder Hessenberg
reduction) takes about half the time. Its eigenvalues differ from numpy's in the last digits: both are backward
stable, and the two spectral radii differ by at most ~1e-13 of the matrix's norm on random
matrices of order 1 to 70, by up to ~7e-12 on drawn loops whose eigenvalues are ill conditioned
(each solver then as far from the 40-digit value as from the other; tests/analysis/test_eigen.py).
So numpy decides every matrix on which the two could give another verdict: each whose spectral
radius lies within GUARD of 1 (there the verdict is numpy's, bit for bit; the paper case's gain
edges' checks at k (1 -+ 1e-4) sit 4e-8 to 1e-6 from it), each the iteration did not converge on
or that overflowed, every matrix larger than the solver's workspace, and all of them where no
host C compiler can build and load a library. (An eigenvalue so ill conditioned that both
solvers' errors exceed GUARD can be judged differently by the two within that error of
|z| = 1: there neither verdict is more than rounding.)
"""

from __future__ import annotations

import ctypes
import functools

import numpy as np

from ..backends.cfamily import template_dir
from ..backends.toolchain import CompileError, ToolchainError, host_library, host_library_available

GUARD = 1e-8  # |spectral radius - 1| up to which numpy decides (1000 x the largest difference seen)
ORDER_MAX = 96  # the compiled solver's largest order (HCSYNTH_EIG_MAX)
FLAGS = ("-std=c99", "-O2")


@functools.lru_cache(maxsize=1)
def _solver():
    """The compiled ``hcsynth_eigenvalues`` (built once per machine), or None where it cannot be."""
    path = template_dir() / "engine" / "eigenvalues.c"
    if not path.is_file() or not host_library_available():
        return None
    try:
        lib = ctypes.CDLL(host_library("eigen", (("eigenvalues.c", path.read_text(), FLAGS),), ("-lm",)))
    except (ToolchainError, CompileError, OSError):
        return None
    fn = lib.hcsynth_eigenvalues
    fn.restype = ctypes.c_long
    fn.argtypes = [ctypes.c_long, ctypes.c_int] + [ctypes.c_void_p] * 4
    return fn


def compiled_eigvals(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The compiled solver's own eigenvalues (R, S) of the finite matrices ``mats`` (R, S, S) and
    its status per matrix (0: converged and finite); None where it is not available."""
    fn = _solver()
    a = np.ascontiguousarray(mats, dtype=np.float64)
    R, S = a.shape[0], a.shape[-1]
    if fn is None or not 1 <= S <= ORDER_MAX:
        return None
    wr, wi = np.empty((R, S)), np.empty((R, S))
    status = np.zeros(R, dtype=np.intc)
    if R:
        fn(R, S, a.ctypes.data, wr.ctypes.data, wi.ctypes.data, status.ctypes.data)
    ev = np.empty((R, S), dtype=complex)
    ev.real, ev.imag = wr, wi  # (no arithmetic on a flagged matrix's leftovers)
    return ev, status


def eigvals(mats: np.ndarray) -> np.ndarray:
    """The eigenvalues (R, S) of the finite real matrices ``mats`` (R, S, S): the compiled
    solver's, numpy's wherever the two could give another verdict (see the module)."""
    mats = np.asarray(mats, dtype=np.float64)
    got = compiled_eigvals(mats)
    if got is None:
        return np.linalg.eigvals(mats)
    ev, status = got
    with np.errstate(invalid="ignore"):
        radius = np.max(np.abs(ev), axis=1)
    redo = (status != 0) | ~(np.abs(radius - 1.0) > GUARD)
    if redo.any():
        ev[redo] = np.linalg.eigvals(mats[redo])
    return ev
