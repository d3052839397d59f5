"""hcsynth/analysis/eigen.py: the drawn loops' compiled eigenvalue solver, against numpy's
LAPACK and closed forms, and numpy deciding every verdict near |z| = 1."""

from __future__ import annotations

import numpy as np
import pytest

from hcsynth import design, load_spec, parse_spec
from hcsynth.analysis import eigen, true_loop
from hcsynth.errors import HcsynthError
from hcsynth.robust.sampling import draw_samples

from conftest import EXAMPLES
from helpers import random_box_spec


def _solver_or_fail():
    got = eigen.compiled_eigvals(np.eye(2)[None])
    assert got is not None, "the host C compiler builds and loads the solver here (CI installs gcc)"


def _distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per row, the largest distance from an eigenvalue of either set to the nearest of the other."""
    d = np.abs(a[:, :, None] - b[:, None, :])
    return np.maximum(d.min(axis=2).max(axis=1), d.min(axis=1).max(axis=1))


def test_the_compiled_solver_agrees_with_numpy_on_random_matrices():
    _solver_or_fail()
    g = np.random.default_rng(7)
    for n, count in [(1, 200), (2, 2000), (3, 2000), (4, 2000), (5, 3000), (6, 2000), (8, 2000), (10, 1000),
                     (12, 500), (30, 100), (70, 20)]:
        for scale in (1.0, 1e-120, 1e120):
            A = g.standard_normal((count, n, n)) * scale
            ev, status = eigen.compiled_eigvals(A)
            assert not status.any()
            ref = np.linalg.eigvals(A)
            norm = np.linalg.norm(A, axis=(1, 2))
            assert (_distance(ev, ref) <= 1e-12 * n * norm).all(), (n, scale)
            assert np.max(np.abs(np.abs(ev).max(1) - np.abs(ref).max(1)) / norm) < 1e-13 * n


def test_the_compiled_solver_against_closed_forms():
    _solver_or_fail()
    g = np.random.default_rng(8)

    def one(A):
        ev, status = eigen.compiled_eigvals(np.asarray(A, dtype=float)[None])
        assert status[0] == 0
        return ev[0]

    # triangular and diagonal: the diagonal
    for n in (1, 3, 6, 11):
        T = np.triu(g.standard_normal((n, n)))
        assert np.sort_complex(one(T)) == pytest.approx(np.sort_complex(np.diag(T).astype(complex)), abs=1e-13)
    # the zero matrix and a nilpotent shift: all zero
    assert np.all(one(np.zeros((4, 4))) == 0)
    assert np.abs(one(np.eye(5, k=1))).max() == 0
    # companion matrices of polynomials with known roots (real and complex pairs, inside and outside)
    for _ in range(50):
        re = g.uniform(-1.5, 1.5, 2)
        pair = g.uniform(0.2, 1.4) * np.exp(1j * g.uniform(0.1, 3.0))
        roots = np.concatenate([re, [pair, np.conj(pair)], g.uniform(-1, 1, 1)])
        c = np.real(np.poly(roots))
        comp = np.zeros((5, 5))
        comp[0] = -c[1:]
        comp[1:, :-1] = np.eye(4)
        assert _distance(one(comp)[None], roots[None])[0] < 1e-9
    # a rotation's pair on the unit circle, in a random basis
    for theta in (0.01, 1.0, 3.1):
        V = g.standard_normal((2, 2)) + 3 * np.eye(2)
        R = V @ np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]]) @ np.linalg.inv(V)
        assert np.sort_complex(one(R)) == pytest.approx(np.array([np.exp(-1j * theta), np.exp(1j * theta)]), abs=1e-13)
    # the cyclic shift, on which the plain Francis shifts stall (the exceptional shifts move it): the cube roots of 1
    P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert _distance(one(P)[None], np.exp(2j * np.pi * np.arange(3) / 3)[None])[0] < 1e-14
    # a Jordan block: its eigenvalue to the square root of the rounding
    assert np.abs(one(np.array([[0.5, 1.0], [0.0, 0.5]])) - 0.5).max() < 1e-7


def test_numpy_decides_every_matrix_near_the_circle_and_where_no_solver_is(monkeypatch):
    _solver_or_fail()
    g = np.random.default_rng(9)
    mats = []
    for t in np.concatenate([np.linspace(-0.9, 0.9, 25) * eigen.GUARD, [0.3, -0.3]]):  # radius 1 + t
        V = g.standard_normal((4, 4)) + 4 * np.eye(4)
        D = np.zeros((4, 4))
        D[:2, :2] = (1 + t) * np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
        D[2, 2], D[3, 3] = 0.5, -0.2
        mats.append(V @ D @ np.linalg.inv(V))
    mats = np.array(mats)
    ev = eigen.eigvals(mats)
    ref = np.linalg.eigvals(mats)
    own, _ = eigen.compiled_eigvals(mats)
    assert np.array_equal(ev[:-2], ref[:-2])  # near the circle: numpy's, bit for bit
    assert np.array_equal(ev[-2:], own[-2:]) and not np.array_equal(ev[-2:], ref[-2:])  # far: the solver's
    # too large for the solver's workspace, and no solver at all: numpy's throughout
    big = g.standard_normal((2, eigen.ORDER_MAX + 1, eigen.ORDER_MAX + 1))
    assert eigen.compiled_eigvals(big) is None and np.array_equal(eigen.eigvals(big), np.linalg.eigvals(big))
    monkeypatch.setattr(eigen, "_solver", lambda: None)
    assert np.array_equal(eigen.eigvals(mats), ref)


def test_drawn_loops_get_numpys_verdicts_and_margins(monkeypatch):
    """Every example box and random boxes of every law: the linear analysis with the compiled
    solver gives numpy's verdict on every loop and its margins to 1e-9; the two solvers' spectral
    radii differ by far less than GUARD (and not at all would mean the solver was not used)."""
    _solver_or_fail()
    g = np.random.default_rng(31)
    designs = [design(load_spec(EXAMPLES / f"{n}.yaml")) for n in ("robust-hc-p5", "hc-p5-scheduled")]
    for i in range(10):
        try:
            designs.append(design(parse_spec(random_box_spec(g, i), source=f"<random {i}>")))
        except HcsynthError:
            continue
    worst = 0.0
    for d in designs:
        samples = draw_samples(d.spec.uncertainty, np.arange(60), "beta")
        fast = true_loop.linear_analysis(d, samples)
        with monkeypatch.context() as m:
            m.setattr(true_loop, "eigvals", np.linalg.eigvals)
            ref = true_loop.linear_analysis(d, samples)
        assert np.array_equal(fast["linear_stable"], ref["linear_stable"]), d.spec.name
        for k, v in ref.items():
            a, b = np.asarray(fast[k], dtype=float), np.asarray(v, dtype=float)
            same = (np.isnan(a) & np.isnan(b)) | (np.abs(a - b) <= 1e-9 * np.maximum(1.0, np.abs(b)))
            assert same.all(), (d.spec.name, k, a[~same][:3], b[~same][:3])
        worst = max(worst, float(np.nanmax(np.abs(fast["spectral_radius"] - ref["spectral_radius"]))))
    assert len(designs) >= 10 and 0 < worst < eigen.GUARD / 100


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_the_solver_source_is_warning_free_c99(cc, tmp_path):
    import shutil

    from hcsynth.backends.cfamily import template_dir
    from hcsynth.backends.toolchain import STRICT_C, run

    assert shutil.which(cc), f"{cc} is on PATH (CI installs it)"
    run([cc, *STRICT_C, "-O2", "-c", str(template_dir() / "engine" / "eigenvalues.c"), "-o", str(tmp_path / "e.o")])


def test_extreme_and_structured_matrices_end_in_numbers_or_a_flag():
    """Entries over the whole exponent range, zero rows and columns, permutations, huge and tiny
    blocks side by side: the solver ends on every one (its iteration is bounded), and what it
    returns with status 0 is finite and numpy's spectrum to rounding; eigvals() is then numpy's
    or within that of it."""
    _solver_or_fail()
    g = np.random.default_rng(10)
    mats = []
    for _ in range(400):
        n = int(g.integers(1, 9))
        A = g.standard_normal((n, n)) * 10.0 ** g.uniform(-300, 300, (n, n))
        A[g.random((n, n)) < 0.3] = 0.0
        mats.append(A)
    for n in (2, 5, 8):
        mats.append(np.eye(n)[g.permutation(n)])
        B = np.zeros((n, n))
        B[0, -1], B[-1, 0] = 1e300, 1e-300
        mats.append(B)
    flagged = 0
    for A in mats:
        ev, status = eigen.compiled_eigvals(A[None])
        ref = np.linalg.eigvals(A)
        got = eigen.eigvals(A[None])[0]
        if status[0] != 0:
            flagged += 1
            assert np.array_equal(got, ref, equal_nan=True)  # numpy's, bit for bit
        else:
            assert np.all(np.isfinite(ev))
            scale = max(np.abs(A).max(), np.finfo(float).tiny)
            # a spectrum over hundreds of decades: each eigenvalue to rounding of the norm, or relative
            d = np.abs(ev[0][:, None] - ref[None, :]).min(axis=1)
            assert np.all((d <= 1e-10 * scale) | (d <= 1e-6 * np.abs(ev[0]))), (A, ev, ref)
            assert np.array_equal(got, ref) or np.array_equal(got, ev[0])
    assert 0 < flagged < len(mats) // 4  # overflows on the way are flagged, not returned


def test_without_a_usable_compiler_the_drawn_loops_get_numpys_eigenvalues(monkeypatch):
    """CC naming nothing executable: the solver is not built (no traceback), every matrix is numpy's."""
    from hcsynth.backends import toolchain

    mats = np.random.default_rng(11).standard_normal((50, 6, 6))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(toolchain, "_PROBES", {})
    eigen._solver.cache_clear()
    try:
        assert eigen.compiled_eigvals(mats) is None
        assert np.array_equal(eigen.eigvals(mats), np.linalg.eigvals(mats))
    finally:
        eigen._solver.cache_clear()  # the next test builds (or finds) the real one again
