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

    d = make_design("kelvin_boltzmann")
    w = np.array([0.01, 0.7, 5.0, 88.0, 1234.0, math.pi / d.sample_time])
    got = d.loop().response(w)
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


def _closed_loop_stable(sys_loop, k=1.0, delay=0, ts=None):
    """python-control: the unity feedback of k z^-d L(z) is stable (its poles inside |z| = 1)."""
    L = k * sys_loop
    if delay:
        L = L * control.tf([1.0], [1.0] + [0.0] * delay, ts)
    return bool(np.all(np.abs(control.poles(control.feedback(L, 1))) < 1.0))


@pytest.mark.parametrize("example", ["paper-hc-p5", "paper-kb-p5", "paper-el-p2", "hc-p5-time-varying"])
def test_gain_interval_and_delay_margin_are_the_stability_boundaries(example, example_designs):
    """Checked on python-control's closed loops, not on hcsynth's closed-loop matrix."""
    d = example_designs[example]
    mg = d.margins
    loop = d.to_control().loop
    k_low, k_high = mg.gain_interval
    assert 0 < k_low < 1 < k_high
    assert _closed_loop_stable(loop, 1.0)
    assert _closed_loop_stable(loop, k_low * 1.02) and not _closed_loop_stable(loop, k_low * 0.98)
    assert _closed_loop_stable(loop, k_high * 0.98) and not _closed_loop_stable(loop, k_high * 1.02)
    assert mg.gain_margin_low_db == pytest.approx(-20 * np.log10(k_low))
    assert mg.gain_margin_db == pytest.approx(20 * np.log10(k_high), abs=1e-6)  # the classical GM is k_high
    # whole samples of delay: stable up to the margin, unstable past it
    d_ok = int(np.floor(mg.delay_margin_samples))
    assert _closed_loop_stable(loop, delay=d_ok, ts=d.sample_time)
    assert not _closed_loop_stable(loop, delay=d_ok + 1, ts=d.sample_time)
    assert mg.delay_margin_s == pytest.approx(mg.delay_margin_samples * d.sample_time)
    # modulus margin: min |1 + L| on a dense independent grid (python-control's frequency response)
    w = np.linspace(1.0, np.pi / d.sample_time, 40000)
    resp = loop(np.exp(1j * w * d.sample_time))
    assert mg.modulus_margin == pytest.approx(float(np.min(np.abs(1 + resp))), rel=2e-3)
    assert mg.modulus_margin <= 1.0


def test_the_papers_design_loses_14_degrees_a_sample_and_is_unstable_with_5(example_designs):
    d = example_designs["paper-hc-p5"]
    mg = d.margins
    per_sample = np.degrees(mg.gain_crossover_rad_s * d.sample_time)
    assert 13.5 < per_sample < 14.5
    assert 4 < mg.delay_margin_samples < 5


def test_a_conditionally_stable_loop_reports_its_lower_gain_margin():
    """The Kelvin-Voigt design of the robustness issue: GM 57.7 dB upward, but a phase crossover
    at 17.8 rad/s where a ~10x softer tissue is unstable; simulation confirms it."""
    from hcsynth import metrics, simulate
    from hcsynth.physics.laws import Contact

    d = make_design("kelvin_voigt", [-20.0, -20.0], contact={"model": "kelvin_voigt", "K": 500.0, "b": 5.0},
                    operating_point={"force": 2.0}, sample_time=0.0005)
    mg = d.margins
    assert mg.gain_margin_db > 50
    assert mg.gain_margin_low_rad_s == pytest.approx(17.8, rel=0.01)
    assert 18 < mg.gain_margin_low_db < 22
    k_low = mg.gain_interval[0]
    soft, softer = (Contact("kelvin_voigt", {"K": 500.0 * f, "b": 5.0 * f}) for f in (2 * k_low, 0.8 * k_low))
    ref = d.spec.simulation.reference
    assert metrics(simulate(d, tissue=soft, duration=4.0), ref)["peak_n"] < 3 * ref.final
    assert metrics(simulate(d, tissue=softer, duration=4.0), ref)["peak_n"] > 5 * ref.final
    from hcsynth.cli.report import warnings_for

    assert not any("tissue half as stiff" in w for w in warnings_for(d))


def test_warnings_name_a_loop_that_a_softer_tissue_or_two_samples_of_delay_break():
    from hcsynth.cli.report import warnings_for

    fast = make_design("hunt_crossley", [-150.0, -150.0])
    assert fast.margins.delay_margin_samples < 2
    assert any("delay margin 1.86 samples is under 2 samples" in t for t in warnings_for(fast))
    assert not any("delay margin" in t for t in warnings_for(make_design("hunt_crossley")))
    # a loop whose gain may not halve (the rule, on margins set by hand)
    import dataclasses

    d = make_design("hunt_crossley")
    d.__dict__["margins"] = dataclasses.replace(d.margins, gain_interval=(0.6, 28.0), gain_margin_low_db=4.44)
    assert any("may fall only to 0.6x" in t and "tissue half as stiff" in t for t in warnings_for(d))
