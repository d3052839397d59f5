"""Linearization equals the closed forms of docs/method.md (eq. 9-11)."""

import math

import numpy as np
import pytest

from hcsynth.errors import DesignError
from hcsynth.physics.equilibrium import EquilibriumError, equilibrium
from hcsynth.physics.laws import Contact
from hcsynth.physics.linearize import linearize

from conftest import make_spec

FORCES = [0.5, 2.0, 5.0, 10.0, 15.0, 20.0]


def rel(a, b):
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("force", FORCES)
@pytest.mark.parametrize("K,lam,beta", [(2000.0, 40000.0, 1.23), (1732.23, 41891.57, 1.3), (500.0, 100.0, 0.9)])
def test_hunt_crossley_linearization_matches_eq_9_to_11(force, K, lam, beta):
    lin = linearize(Contact("hunt_crossley", {"K": K, "lambda": lam, "beta": beta}), force)
    x_s = (force / K) ** (1 / beta)  # eq. 9
    assert rel(lin.x_s, x_s) < 1e-10
    assert rel(lin.K_tilde, K * beta * x_s ** (beta - 1)) < 1e-10  # eq. 10
    assert rel(lin.lambda_tilde, lam * x_s**beta) < 1e-10  # damping x^beta (docs/method.md)
    assert rel(lin.offset, (1 - beta) * force) < 1e-9  # eq. 11
    assert lin.lag == 0.0


@pytest.mark.parametrize("force", FORCES)
def test_hunt_crossley_eq6_damping_exponent_is_an_explicit_option(force):
    K, lam, beta = 2000.0, 40000.0, 1.23
    lin = linearize(Contact("hunt_crossley", {"K": K, "lambda": lam, "beta": beta}, "beta_minus_1"), force)
    x_s = (force / K) ** (1 / beta)
    assert rel(lin.lambda_tilde, lam * x_s ** (beta - 1)) < 1e-10
    assert rel(lin.K_tilde, K * beta * x_s ** (beta - 1)) < 1e-10


@pytest.mark.parametrize("force", FORCES)
def test_linear_laws_linearize_to_their_own_coefficients(force):
    kv = linearize(Contact("kelvin_voigt", {"K": 629.11, "b": 112.72}), force)
    assert rel(kv.x_s, force / 629.11) < 1e-12 and kv.K_tilde == pytest.approx(629.11, rel=1e-14)
    assert kv.lambda_tilde == pytest.approx(112.72, rel=1e-14) and abs(kv.offset) < 1e-12
    kb = linearize(Contact("kelvin_boltzmann", {"K": 636.05, "eta": 156.92, "gamma": 0.052}), force)
    assert rel(kb.x_s, force / 636.05) < 1e-12 and kb.lag == 0.052
    assert kb.K_tilde == pytest.approx(636.05, rel=1e-14) and kb.lambda_tilde == pytest.approx(156.92, rel=1e-14)
    el = linearize(Contact("elastic", {"K": 628.92}), force)
    assert el.lambda_tilde == 0.0 and rel(el.x_s, force / 628.92) < 1e-12


def test_maxwell_design_is_refused_with_the_reason():
    """The physics says why (no YAML path there); the spec names the field."""
    with pytest.raises(EquilibriumError, match="no static stiffness"):
        linearize(Contact("maxwell", {"b": 349.58, "alpha": 0.27}), 5.0)
    with pytest.raises(DesignError, match="contact.model: maxwell has no static stiffness"):
        make_spec(contact={"model": "maxwell", "b": 349.58, "alpha": 0.27}, poles=[-5.0, -5.0])


def test_hunt_crossley_law_is_table_1():
    lw = Contact("hunt_crossley", {"K": 2000.0, "lambda": 40000.0, "beta": 1.23})
    x, xd = 0.006, 0.01
    assert float(lw.rhs(x, xd)) == pytest.approx(2000 * x**1.23 + 40000 * x**1.23 * xd, rel=1e-14)
    assert equilibrium(lw, 5.0) == pytest.approx(math.pow(5 / 2000, 1 / 1.23), rel=1e-12)


def test_batch_linearization_equals_the_single_one():
    from hcsynth.physics.linearize import linearize_batch

    P = {"K": np.array([1500.0, 2000.0, 2500.0]), "lambda": np.array([40000.0, 42000.0, 38000.0]),
         "beta": np.array([1.2, 1.23, 1.3])}
    F = np.array([2.0, 5.0, 20.0])
    lin = linearize_batch("hunt_crossley", P, F)
    for i in range(3):
        one = linearize(Contact("hunt_crossley", {k: float(v[i]) for k, v in P.items()}), float(F[i]))
        for key in ("x_s", "K_tilde", "lambda_tilde", "offset"):
            assert lin[key][i] == pytest.approx(getattr(one, key), rel=1e-13), key
