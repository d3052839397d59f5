"""hcsynth/physics/equilibrium.py: the batch equilibria against the closed form, and the kept batches."""

import numpy as np

from hcsynth.physics import equilibrium as eq


def _tissues(n=300, seed=4):
    rng = np.random.default_rng(seed)
    return {"K": rng.uniform(500, 3000, n), "lambda": rng.uniform(1e3, 5e4, n), "beta": rng.uniform(0.9, 1.6, n)}


def test_batch_equilibria_are_eq_9():
    p = _tissues()
    force = np.linspace(0.1, 20.0, 300)
    x = eq.equilibria("hunt_crossley", p, force)
    assert np.max(np.abs(x / (force / p["K"]) ** (1 / p["beta"]) - 1)) < 1e-12


def test_a_batch_asked_again_is_not_solved_again_and_the_caller_owns_its_copy(monkeypatch):
    """A robustness chunk asks for the same batch for its validity, its closed loops' rest and
    its linearization: the last batches are kept (by their exact bytes), with the same numbers."""
    p = _tissues(seed=5)
    first = eq.equilibria("hunt_crossley", p, 5.0)
    solved = []
    real = eq._solver
    monkeypatch.setattr(eq, "_solver", lambda *a: solved.append(a) or real(*a))
    first[:] = -1.0  # the caller's array is its own
    again = eq.equilibria("hunt_crossley", p, 5.0)
    assert solved == [] and np.all(again > 0)
    assert np.array_equal(again, eq.equilibria("hunt_crossley", p, np.full(300, 5.0)))  # same bytes once broadcast
    p2 = dict(p, K=np.nextafter(p["K"], np.inf))  # one ulp of stiffness is another batch
    other = eq.equilibria("hunt_crossley", p2, 5.0)
    assert len(solved) == 1 and not np.array_equal(other, again)
    for i in range(eq.SOLVED_MAX + 1):  # bounded: the oldest batches go
        eq.equilibria("hunt_crossley", _tissues(8, seed=100 + i), 5.0)
    assert len(eq._SOLVED) == eq.SOLVED_MAX
