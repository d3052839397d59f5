"""hcsynth/numerics.py: the ball arithmetic certification's plant bounds rest on encloses what
50-digit arithmetic (mpmath) computes for members of the balls."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from hcsynth.numerics import Ball, ball_expm_minus_identity, expm_minus_identity


def _members(B: Ball, rng, k: int) -> list:
    """k members of a ball: its corners' signs at random, and its midpoint."""
    return [B.c] + [B.c + B.r * rng.choice([-1.0, 1.0], B.c.shape) * rng.random(B.c.shape) ** 0.1 for _ in range(k)]


def _inside(B: Ball, exact) -> bool:
    lo, hi = B.lo_hi()
    return bool(np.all(lo <= exact) and np.all(exact <= hi))


@pytest.mark.parametrize("seed", range(4))
def test_ball_products_and_sums_contain_every_members_exact_result(seed):
    mpmath.mp.dps = 50
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    A = Ball(rng.normal(size=(n, n)) * 10 ** rng.uniform(-4, 2, (n, n)), np.abs(rng.normal(size=(n, n))) * 1e-6)
    B = Ball(rng.normal(size=(n, n)), np.abs(rng.normal(size=(n, n))) * 1e-9)
    prod, total, scaled = A @ B, A + B, A.scale(0.3, 0.7)
    for a, b in zip(_members(A, rng, 6), _members(B, rng, 6)):
        ma, mb = mpmath.matrix(a.tolist()), mpmath.matrix(b.tolist())
        assert _inside(prod, np.array((ma * mb).tolist(), dtype=float))
        assert _inside(total, np.array((ma + mb).tolist(), dtype=float))
        assert _inside(scaled, a * 0.3) and _inside(scaled, a * 0.7)


@pytest.mark.parametrize("seed", range(6))
def test_the_ball_exponential_contains_the_exponential_of_every_member(seed):
    """Norms from 1e-3 (one squaring-free series) to 30 (several squarings), radii from 0 to
    1e-3 relative: expm(M) - I of members (mpmath, 50 digits) inside the ball; with radius 0
    the ball is tight (1e-13 of the largest entry at the norms of sampled plants, below 1; 1e-7
    after squarings) and holds the tool's own delta-form exponential."""
    mpmath.mp.dps = 50
    rng = np.random.default_rng(10 + seed)
    n = int(rng.integers(2, 9))
    c = rng.normal(size=(n, n)) * 10 ** rng.uniform(-3, 1.5)
    for rel in (0.0, 1e-12, 1e-6, 1e-3):
        X = Ball(c, np.abs(c) * rel)
        E = ball_expm_minus_identity(X)
        for m in _members(X, rng, 3 if rel else 0):
            exact = mpmath.expm(mpmath.matrix(m.tolist())) - mpmath.eye(n)
            assert _inside(E, np.array(exact.tolist(), dtype=float)), (n, rel)
        if rel == 0.0:
            small = np.max(np.sum(np.abs(c), axis=1)) <= 1.0  # the sampled plants' norms: no squaring
            assert np.max(E.r) <= (1e-13 if small else 1e-7) * np.max(np.abs(E.c))
            assert _inside(E, np.array(expm_minus_identity(c)))


def test_a_ball_refuses_a_negative_radius_or_a_non_finite_midpoint():
    with pytest.raises(ValueError):
        Ball(np.ones(2), -np.ones(2))
    with pytest.raises(ValueError):
        Ball(np.array([np.inf, 0.0]))
