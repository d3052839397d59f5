"""hcsynth/physics/linearize.py: each law linearized at the operating force."""

import numpy as np
import pytest

from hcsynth.physics.laws import Contact
from hcsynth.physics.linearize import linearize

from conftest import CONTACTS


FORCES = [0.5, 2.0, 5.0, 10.0, 15.0, 20.0]


def rel(a, b):
    return abs(a - b) / abs(b)


P = {k: v for k, v in CONTACTS["qlv"].items() if k != "model"}


QLV = Contact("qlv", P)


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
def test_linear_laws_linearize_to_their_own_coefficients(force):
    kv = linearize(Contact("kelvin_voigt", {"K": 629.11, "b": 112.72}), force)
    assert rel(kv.x_s, force / 629.11) < 1e-12 and kv.K_tilde == pytest.approx(629.11, rel=1e-14)
    assert kv.lambda_tilde == pytest.approx(112.72, rel=1e-14) and abs(kv.offset) < 1e-12
    kb = linearize(Contact("kelvin_boltzmann", {"K": 636.05, "eta": 156.92, "gamma": 0.052}), force)
    assert rel(kb.x_s, force / 636.05) < 1e-12 and kb.lag == 0.052
    assert kb.K_tilde == pytest.approx(636.05, rel=1e-14) and kb.lambda_tilde == pytest.approx(156.92, rel=1e-14)
    el = linearize(Contact("elastic", {"K": 628.92}), force)
    assert el.lambda_tilde == 0.0 and rel(el.x_s, force / 628.92) < 1e-12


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


def test_linearization_is_the_closed_form_of_the_issue():
    for force in (0.5, 5.0, 20.0):
        lin = linearize(QLV, force)
        x_s = (force / P["K"]) ** (1 / P["beta"])
        slope = P["beta"] * x_s ** (P["beta"] - 1)
        assert lin.x_s == pytest.approx(x_s, rel=1e-12)
        assert lin.K_tilde == pytest.approx(P["K"] * slope, rel=1e-12)
        assert lin.lambda_tilde == pytest.approx(P["eta"] * slope, rel=1e-12)
        assert lin.lag == P["gamma"]
