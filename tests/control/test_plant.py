"""hcsynth/control/plant.py: the sampled plant."""

import numpy as np
import pytest
import scipy.linalg as sl

from hcsynth.control.plant import continuous_plant, discretize
from hcsynth.numerics import expm_minus_identity
from hcsynth.physics.laws import Contact
from hcsynth.physics.linearize import linearize

from conftest import CONTACTS


def _contact(model):
    c = dict(CONTACTS[model])
    c.pop("model")
    return Contact(model, c)


@pytest.mark.parametrize("model", list(CONTACTS))
@pytest.mark.parametrize("ts", [1e-4, 1e-3, 1e-2])
def test_zoh_equals_scipy_expm_of_the_augmented_matrix(model, ts):
    plant = continuous_plant(linearize(_contact(model), 5.0), 0.05)
    dp = discretize(plant, ts)
    n = plant.order
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = plant.A
    M[:n, n:] = plant.B
    E = sl.expm(M * ts)
    assert np.max(np.abs(dp.Phi - E[:n, :n])) < 1e-12
    assert np.max(np.abs(dp.Gamma - E[:n, n:])) <= 1e-12 * max(1.0, np.max(np.abs(E[:n, n:])))


def test_expm_handles_large_norms_by_scaling():
    A = np.array([[-30.0, 12.0, 1.0], [-4.0, 0.0, 7.0], [2.0, 0.5, -9.0]])
    assert np.allclose(np.eye(len(A)) + np.array(expm_minus_identity(A)), sl.expm(A), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("model", list(CONTACTS))
def test_realization_is_the_transfer_function_of_sec_3(model):
    c = _contact(model)
    lin = linearize(c, 5.0)
    kv = 0.05
    plant = continuous_plant(lin, kv)
    assert plant.C[0, 0] == 1.0 and not plant.C[0, 1:].any()  # first state = F (eq. 24)
    for s in [0.3j, 2.0 + 1.0j, 40j, -3.0 + 7j]:
        G = (plant.C @ np.linalg.solve(s * np.eye(plant.order) - plant.A, plant.B))[0, 0]
        if model == "kelvin_boltzmann":
            want = (c["eta"] * s + c["K"]) / ((c["gamma"] * s + 1) * (s**2 + kv * s))
        elif model == "qlv":  # K_tilde = K beta x_s^(beta-1), eta_tilde = eta beta x_s^(beta-1) (closed forms)
            x_s = (5.0 / c["K"]) ** (1 / c["beta"])
            slope = c["beta"] * x_s ** (c["beta"] - 1)
            want = (c["eta"] * slope * s + c["K"] * slope) / ((c["gamma"] * s + 1) * (s**2 + kv * s))
        else:
            want = (lin.lambda_tilde * s + lin.K_tilde) / (s**2 + kv * s)
        assert abs(G - want) < 1e-12 * abs(want)


def test_hunt_crossley_plant_is_eq_24():
    lin = linearize(_contact("hunt_crossley"), 5.0)
    plant = continuous_plant(lin, 0.05)
    assert np.array_equal(plant.A, [[-0.05, 1.0], [0.0, 0.0]])
    assert np.allclose(plant.B[:, 0], [lin.lambda_tilde, lin.K_tilde], rtol=1e-15)
