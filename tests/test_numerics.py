"""hcsynth/numerics.py: the ball arithmetic certification's plant bounds rest on encloses what
exact arithmetic computes for members of the balls: rational products (fractions of the
doubles), and exponentials in 60-digit decimal arithmetic (a Taylor series with its own
scaling and squaring, independent of the code under test)."""

from __future__ import annotations

import decimal
from fractions import Fraction

import numpy as np
import pytest

from hcsynth.numerics import Ball, ball_expm_minus_identity, expm_minus_identity


def _members(B: Ball, rng, k: int) -> list:
    """k members of a ball: near its corners, at random, and its midpoint."""
    return [B.c] + [B.c + B.r * rng.choice([-1.0, 1.0], B.c.shape) * rng.random(B.c.shape) ** 0.1 for _ in range(k)]


def _inside(B: Ball, exact) -> bool:
    """Every entry of ``exact`` (fractions or decimals) within the ball's bounds, compared exactly."""
    lo, hi = B.lo_hi()
    conv = Fraction if isinstance(np.asarray(exact, dtype=object).flat[0], Fraction) else decimal.Decimal
    return all(conv(float(a)) <= e <= conv(float(b)) for a, e, b in zip(lo.flat, np.asarray(exact, dtype=object).flat, hi.flat))


def _exact(a) -> np.ndarray:
    return np.vectorize(Fraction, otypes=[object])(np.asarray(a, dtype=float))


def _expm_minus_identity_60_digits(m: np.ndarray) -> np.ndarray:
    """expm(m) - I in 60-digit decimals: X = m / 2^s with |X| <= 1/8, 60 Taylor terms (their
    remainder below 1e-100), then (I + D)^2 - I = 2 D + D^2 s times."""
    ctx = decimal.Context(prec=60)
    n = m.shape[0]
    M = [[ctx.create_decimal(float(v)) for v in row] for row in m]
    norm = max(sum(abs(v) for v in row) for row in M)
    s = 0
    while norm > decimal.Decimal("0.125"):
        norm /= 2
        s += 1
    X = [[ctx.divide(v, 2 ** s) for v in row] for row in M]

    def mul(A, B):
        return [[ctx.create_decimal(sum((A[i][k] * B[k][j] for k in range(n)), decimal.Decimal(0)))
                 for j in range(n)] for i in range(n)]

    D, term = [row[:] for row in X], [row[:] for row in X]
    for k in range(2, 61):
        term = [[ctx.divide(v, k) for v in row] for row in mul(term, X)]
        D = [[a + b for a, b in zip(r1, r2)] for r1, r2 in zip(D, term)]
    for _ in range(s):
        sq = mul(D, D)
        D = [[2 * a + b for a, b in zip(r1, r2)] for r1, r2 in zip(D, sq)]
    return np.array(D, dtype=object)


@pytest.mark.parametrize("seed", range(4))
def test_ball_products_and_sums_contain_every_members_exact_result(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    A = Ball(rng.normal(size=(n, n)) * 10 ** rng.uniform(-4, 2, (n, n)), np.abs(rng.normal(size=(n, n))) * 1e-6)
    B = Ball(rng.normal(size=(n, n)), np.abs(rng.normal(size=(n, n))) * 1e-9)
    prod, total, scaled = A @ B, A + B, A.scale(0.3, 0.7)
    for a, b in zip(_members(A, rng, 6), _members(B, rng, 6)):
        ea, eb = _exact(a), _exact(b)
        assert _inside(prod, ea @ eb)
        assert _inside(total, ea + eb)
        assert _inside(scaled, ea * Fraction(0.3)) and _inside(scaled, ea * Fraction(0.7))


@pytest.mark.parametrize("seed", range(6))
def test_the_ball_exponential_contains_the_exponential_of_every_member(seed):
    """Norms from 1e-3 (one squaring-free series) to 30 (several squarings), radii from 0 to
    1e-3 relative: expm(M) - I of members (60 digits) inside the ball; with radius 0 the ball
    is tight (1e-13 of the largest entry at the norms of sampled plants, below 1; 1e-7 after
    squarings) and holds the tool's own delta-form exponential."""
    rng = np.random.default_rng(10 + seed)
    n = int(rng.integers(2, 9))
    c = rng.normal(size=(n, n)) * 10 ** rng.uniform(-3, 1.5)
    for rel in (0.0, 1e-12, 1e-6, 1e-3):
        X = Ball(c, np.abs(c) * rel)
        E = ball_expm_minus_identity(X)
        for m in _members(X, rng, 2 if rel else 0):
            assert _inside(E, _expm_minus_identity_60_digits(m)), (n, rel)
        if rel == 0.0:
            small = np.max(np.sum(np.abs(c), axis=1)) <= 1.0  # the sampled plants' norms: no squaring
            assert np.max(E.r) <= (1e-13 if small else 1e-7) * np.max(np.abs(E.c))
            assert _inside(E, _exact(np.array(expm_minus_identity(c))))


def test_the_60_digit_reference_is_the_exponential():
    """The reference itself against closed forms: a rotation generator and a nilpotent block."""
    t = 0.7
    R = _expm_minus_identity_60_digits(np.array([[0.0, -t], [t, 0.0]]))
    assert float(R[0, 0]) == pytest.approx(np.cos(t) - 1.0, rel=1e-15) and float(R[1, 0]) == pytest.approx(np.sin(t), rel=1e-15)
    N = _expm_minus_identity_60_digits(np.array([[0.0, 3.0], [0.0, 0.0]]))
    assert [float(v) for v in N.flat] == [0.0, 3.0, 0.0, 0.0]


def test_a_ball_refuses_a_negative_radius_or_a_non_finite_midpoint():
    with pytest.raises(ValueError):
        Ball(np.ones(2), -np.ones(2))
    with pytest.raises(ValueError):
        Ball(np.array([np.inf, 0.0]))


def test_the_squarings_are_the_smallest_scaling_that_brings_the_norm_to_a_half():
    """squarings(norm): the smallest s >= 0 with norm / 2^s <= 1/2, checked by its definition
    (division by a power of two is exact) on random norms over 32 decades, on the powers of two
    themselves and their neighbours, and on arrays as on scalars."""
    import math

    import numpy as np

    from hcsynth.numerics import squarings

    g = np.random.default_rng(3)
    powers = [2.0 ** k for k in range(-40, 40)]
    norms = list(10 ** g.uniform(-16, 16, 5000)) + powers + [math.nextafter(p, 0) for p in powers] + \
        [math.nextafter(p, math.inf) for p in powers] + [0.0, 0.5, 1e-300, 1e300]
    for v in norms:
        s = squarings(v)
        assert isinstance(s, int) and s >= 0
        assert v / 2.0 ** s <= 0.5 and (s == 0 or v / 2.0 ** (s - 1) > 0.5), v
    assert squarings(np.array(norms)).tolist() == [squarings(v) for v in norms]
