"""hcsynth/physics/laws.py: the contact laws and their facts."""

import math
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hcsynth import identify as idf
from hcsynth.errors import DesignError
from hcsynth.physics.axis import strain_input, transition
from hcsynth.physics.equilibrium import EquilibriumError, equilibrium
from hcsynth.physics.laws import Contact
from hcsynth.physics.linearize import linearize

from conftest import make_spec, CONTACTS


FORCES = [0.5, 2.0, 5.0, 10.0, 15.0, 20.0]


def rel(a, b):
    return abs(a - b) / abs(b)


P = {k: v for k, v in CONTACTS["qlv"].items() if k != "model"}


QLV = Contact("qlv", P)


def _law_ode(p, x_of_t, xd_of_t):
    K, eta, gamma, beta = p["K"], p["eta"], p["gamma"], p["beta"]

    def f(s, F):
        x, xd = x_of_t(s), xd_of_t(s)
        return [(K * x**beta + eta * beta * x ** (beta - 1) * xd - F[0]) / gamma]
    return f


@pytest.mark.parametrize("force", FORCES)
def test_hunt_crossley_eq6_damping_exponent_is_an_explicit_option(force):
    K, lam, beta = 2000.0, 40000.0, 1.23
    lin = linearize(Contact("hunt_crossley", {"K": K, "lambda": lam, "beta": beta}, "beta_minus_1"), force)
    x_s = (force / K) ** (1 / beta)
    assert rel(lin.lambda_tilde, lam * x_s ** (beta - 1)) < 1e-10
    assert rel(lin.K_tilde, K * beta * x_s ** (beta - 1)) < 1e-10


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


@pytest.mark.parametrize("gamma,h", [(0.5, 1e-3), (0.5, 0.1), (0.02, 0.1)])  # slow and fast against the sampling
def test_reconstruction_from_x_matches_a_tight_ode_solution(gamma, h):
    p = {**P, "gamma": gamma}
    t = np.arange(0.0, 3.0 + h / 2, h)
    x = np.interp(t, [0, 0.1, 1.1, 3.0], [0.002, 0.002, 0.012, 0.012])
    F = idf.reconstruct("qlv", p, t, x, None)  # relaxed at the first sample
    knots = [0.1, 1.1]
    xd = lambda s: 0.01 if 0.1 < s < 1.1 else 0.0  # noqa: E731
    F0 = p["K"] * 0.002 ** p["beta"]
    sol = solve_ivp(_law_ode(p, lambda s: np.interp(s, t, x), xd), (0, 3.0), [F0], t_eval=t, rtol=1e-11,
                    atol=1e-12, max_step=min(gamma, h) / 4, first_step=1e-6)
    assert sol.success
    assert np.max(np.abs(F - sol.y[0])) < 1e-6 * np.max(F), knots


def test_with_beta_one_it_is_kelvin_boltzmann():
    t = np.linspace(0, 2, 2001)
    x = 0.01 * np.minimum(t, 0.5) / 0.5 + 1e-3
    kb = idf.simulate_lag(t, x, 636.05 * x[0], 636.05, 156.92, 0.052)
    q = idf.reconstruct("qlv", {"K": 636.05, "eta": 156.92, "gamma": 0.052, "beta": 1.0}, t, x, None)
    assert np.max(np.abs(q - kb)) < 1e-9 * np.max(kb)


def test_the_strain_input_keeps_the_rest_and_the_kelvin_boltzmann_transition_is_untouched():
    E, e = transition(QLV, 0.05, 1e-3)
    assert E[2, 0] == 0.0 and E[2, 1] == 0.0 and e[2] == 0.0
    si = strain_input(QLV, 1e-3)
    x0 = (0.5 / P["K"]) ** (1 / P["beta"])
    g = x0 ** P["beta"]
    assert E[2, 2] * 0.5 + float(si(np.array([x0]), np.array([x0]))[0]) == pytest.approx(0.5, rel=1e-12)
    assert strain_input(Contact("kelvin_boltzmann", {"K": 1.0, "eta": 1.0, "gamma": 1.0}), 1e-3) is None
    assert g > 0
