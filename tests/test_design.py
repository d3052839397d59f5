"""Pole placement, reference gain, the AOB's Kalman gain and the margins, each against an
independent computation (scipy, python-control, or a closed form)."""

import cmath
import math

import control
import numpy as np
import pytest
import scipy.linalg as sl

from hcsynth.control.design import ackermann

from conftest import make_design, reference

POLE_SETS = {
    "hunt_crossley": [[-5.0, -5.0], [-2.0, -8.0], ["-4+3j", "-4-3j"], [-30.0, -30.0]],
    "elastic": [[-8.0, -8.0], ["-6+6j", "-6-6j"]],
    "kelvin_voigt": [[-5.0, -5.0]],
    "kelvin_boltzmann": [[-5.0, -5.0, -25.0], [-2.0, -2.0, -10.0], ["-5+2j", "-5-2j", -25.0], [-3.0, -4.0, -6.0]],
}
CASES = [(m, p) for m, sets in POLE_SETS.items() for p in sets]


def charpoly(A):
    """Faddeev-LeVerrier: coefficients of det(zI - A), highest first (no eigenvalues involved)."""
    n = A.shape[0]
    coeffs = [1.0]
    Mk = np.zeros_like(A)
    for k in range(1, n + 1):
        Mk = A @ Mk + coeffs[-1] * np.eye(n)
        coeffs.append(-np.trace(A @ Mk) / k)
    return np.array(coeffs)


@pytest.mark.parametrize("model,poles", CASES)
def test_feedback_places_the_requested_discrete_poles(model, poles):
    d = make_design(model, poles)
    ts = d.sample_time
    want_z = [cmath.exp(complex(p) * ts) for p in poles]
    Acl = d.discrete.Phi - d.discrete.Gamma @ d.L
    assert np.max(np.abs(charpoly(Acl) - np.real(np.poly(want_z)))) < 1e-9
    got = np.sort_complex(np.linalg.eigvals(Acl))
    repeated = len(set(map(complex, poles))) < len(poles)
    # a double eigenvalue moves by sqrt(eps): only distinct poles are compared at 1e-9
    tol = 1e-6 if repeated else 1e-9
    assert np.max(np.abs(got - np.sort_complex(want_z))) < tol


@pytest.mark.parametrize("poles", [[-2.0, -7.0], ["-4+3j", "-4-3j"]])
def test_ackermann_agrees_with_python_control_place_for_distinct_poles(poles):
    d = make_design("hunt_crossley", poles)
    z = [cmath.exp(complex(p) * d.sample_time) for p in poles]
    L_ref = control.place(d.discrete.Phi, d.discrete.Gamma, z)
    assert np.allclose(ackermann(d.discrete.Phi, d.discrete.Gamma, z), L_ref, rtol=1e-7)


@pytest.mark.parametrize("model,poles", CASES)
def test_reference_gain_gives_unit_static_gain(model, poles):
    d = make_design(model, poles)
    dp = d.discrete
    cl = control.ss(dp.Phi - dp.Gamma @ d.L, dp.Gamma * d.Lr, dp.C, 0, d.sample_time)
    assert control.dcgain(cl) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann", "elastic"])
def test_on_the_nominal_plant_the_active_state_stays_idle(model):
    """With Lr right, the AOB on its own linear model needs no compensation: y -> r, p -> 0."""
    d = make_design(model)
    dp = d.discrete
    ctrl = reference(d)
    x = np.zeros((d.order, 1))
    ctrl.init(0.0)
    for _ in range(8000):
        u = ctrl.step(float((dp.C @ x)[0, 0]), 1.0)
        x = dp.Phi @ x + dp.Gamma * u
    assert float((dp.C @ x)[0, 0]) == pytest.approx(1.0, abs=1e-6)
    assert abs(ctrl.active_state) < 1e-6


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann", "elastic", "kelvin_voigt"])
def test_steady_state_gain_solves_the_dare_like_scipy(model):
    d = make_design(model)
    P = sl.solve_discrete_are(d.Phi_a.T, d.C_a.T, d.Q, d.R)
    assert np.max(np.abs(d.P_prior - P)) <= 1e-8 * np.max(np.abs(P))
    # residual of the filter DARE at our P, relative to its size
    A, C, Pp = d.Phi_a, d.C_a, d.P_prior
    S = float((C @ Pp @ C.T)[0, 0]) + d.R
    res = A @ Pp @ A.T - (A @ Pp @ C.T) @ (C @ Pp @ A.T) / S + d.Q - Pp
    assert np.max(np.abs(res)) <= 1e-10 * np.max(np.abs(Pp))
    K_ref = P @ C.T / (float((C @ P @ C.T)[0, 0]) + d.R)
    assert np.allclose(d.kalman_gain, K_ref, rtol=1e-7)


def test_filter_gain_is_not_the_predictor_gain_of_dlqe():
    d = make_design("hunt_crossley")
    L_pred, _, _ = control.dlqe(d.Phi_a, np.eye(d.order + 1), d.C_a, d.Q, d.R)
    # dlqe returns Phi_a times the filter gain (docs/method.md)
    assert np.allclose(np.asarray(L_pred), d.Phi_a @ d.kalman_gain, rtol=1e-6)
    assert not np.allclose(np.asarray(L_pred), d.kalman_gain, rtol=1e-3)


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann"])
def test_eq_35_recursion_converges_to_the_steady_state_gain(model):
    """The controller's own eq. 35 (time-varying gain) ends at the DARE's filter gain."""
    d = make_design(model, observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying", "P0": 1.0})
    ctrl = reference(d)
    ctrl.init(0.5)
    ctrl.step(0.5, 0.5)
    first = np.array([ctrl.K[f"K{i}"] for i in range(d.order + 1)])
    for _ in range(20000):
        ctrl.step(0.5, 0.5)
    last = np.array([ctrl.K[f"K{i}"] for i in range(d.order + 1)])
    assert np.allclose(last, d.kalman_gain[:, 0], rtol=1e-8, atol=1e-12)
    assert not np.allclose(first, d.kalman_gain[:, 0], rtol=1e-2)


def independent_loop(d, w):
    """L(e^{jwT}) from the AOB equations solved in the frequency domain (not margins.py).

    With y = Y z^k, xa = X z^k, u = U z^k:  X = (I - K C_a)(Phi_a X + Gamma_a U)/z + K Y,
    U = -[L 1] X;  D = -U/Y, and G from python-control's frequency response of (Phi, Gamma, C).
    """
    m = d.order + 1
    K, Ca, La = d.kalman_gain, d.C_a, d.L_aug
    IKC = np.eye(m) - K @ Ca
    out = []
    zs = np.exp(1j * w * d.sample_time)
    for z in zs:
        top = np.hstack([np.eye(m) - IKC @ d.Phi_a / z, -IKC @ d.Gamma_a / z])
        bot = np.hstack([La, [[1.0]]])
        sol = np.linalg.solve(np.vstack([top, bot]), np.vstack([K, [[0.0]]]))
        out.append(-sol[-1, 0])
    G = control.ss(d.discrete.Phi, d.discrete.Gamma, d.discrete.C, 0, d.sample_time)
    Gw = control.frequency_response(G, w).complex.ravel()
    return np.array(out) * Gw


@pytest.mark.parametrize("model,poles", [("hunt_crossley", [-2.0, -2.0]), ("hunt_crossley", [-8.0, -8.0]),
                                         ("kelvin_boltzmann", [-5.0, -5.0, -25.0]), ("elastic", [-5.0, -5.0])])
def test_margins_agree_with_an_independent_frequency_sweep(model, poles):
    d = make_design(model, poles)
    w = np.logspace(-3, math.log10(math.pi / d.sample_time), 40000)
    w[-1] = math.pi / d.sample_time
    Lw = independent_loop(d, w)
    mag = np.abs(Lw)
    crossings = np.nonzero((mag[:-1] - 1) * (mag[1:] - 1) < 0)[0]
    i = crossings[-1]  # the highest gain crossover
    wgc = np.interp(0.0, [np.log(mag[i + 1]), np.log(mag[i])], [w[i + 1], w[i]])
    pm = 180 + np.degrees(np.angle(Lw[i]))
    pm = (pm + 180) % 360 - 180
    mg = d.margins
    assert mg.gain_crossover_rad_s == pytest.approx(wgc, rel=2e-3)
    assert mg.phase_margin_deg == pytest.approx(pm, abs=0.05)
    ph = np.nonzero((Lw.imag[:-1] * Lw.imag[1:] <= 0) & (Lw.real[:-1] < 0))[0]
    ph = [j for j in ph if w[j] > wgc]
    j = ph[0] if ph else len(w) - 1
    gm = -20 * np.log10(mag[j])
    assert mg.phase_crossover_rad_s == pytest.approx(w[j], rel=2e-3)
    assert mg.gain_margin_db == pytest.approx(gm, abs=0.02)


def test_compensator_state_space_matches_the_independent_loop():
    from hcsynth.control.margins import loop_response

    d = make_design("kelvin_boltzmann")
    w = np.array([0.01, 0.7, 5.0, 88.0, 1234.0, math.pi / d.sample_time])
    got = loop_response(d.discrete, d.Phi_a, d.Gamma_a, d.C_a, d.L_aug, d.kalman_gain, w)
    assert np.allclose(got, independent_loop(d, w), rtol=1e-9)


def test_closed_loop_poles_are_feedback_and_observer_poles():
    """Separation: the closed loop has the placed poles and the filter's eig((I - K C_a) Phi_a)."""
    d = make_design("kelvin_boltzmann", [-2.0, -3.0, -10.0])
    ts = d.sample_time
    obs = np.linalg.eigvals((np.eye(d.order + 1) - d.kalman_gain @ d.C_a) @ d.Phi_a)
    want = sorted([complex(p) for p in d.poles_s] + [complex(np.log(z) / ts) for z in obs],
                  key=lambda s: (s.real, s.imag))
    assert np.allclose(np.array(d.closed_loop_poles), np.array(want), atol=1e-4)


def test_design_is_immutable():
    d = make_design()
    with pytest.raises(AttributeError):
        d.Lr = 2.0
    with pytest.raises(ValueError):
        d.L[0, 0] = 1.0
