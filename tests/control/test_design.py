"""hcsynth/control/design.py: pole placement, the reference gain, the observer, delay-aware and
scheduled designs, the reference filter, the motion model (design.motion: checked against an
internal model built from its definition with scipy's DARE, an independent loop and the goals of
issue 26), and the designs that are refused."""

from __future__ import annotations

import cmath
import control
import json
import math
import numpy as np
import pytest
import scipy.linalg as sl
import scipy.optimize
import scipy.signal
import yaml

import hcsynth
from hcsynth import design, lower, parse_spec, load_spec
from hcsynth.backends.python import PythonController
from hcsynth.control.design import ackermann
from hcsynth.errors import DesignError, HcsynthError
from hcsynth.lower.program import program
from hcsynth.sim.metrics import metrics
from hcsynth.sim.simulate import simulate

from conftest import make_design, reference, EXAMPLES, run_cli, spec_dict
from helpers import Oracle, X149, _linear_step, hc_surface_loop, independent_loop, one_line_exit_2, spec_file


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


DELAY3 = EXAMPLES / "hc-p5-delay3.yaml"


PLAIN3 = EXAMPLES / "hc-p5-plain-delay3.yaml"


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


def _coefficients(d, sigma, precision="double"):
    return PythonController(lower(d, precision)).scheduled_coefficients(lower(d, precision).numeric.scalar(sigma))


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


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


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_the_design_model_carries_the_buffer_and_places_its_poles(delay):
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": delay})
    n = d.plant.order
    assert d.order == n + delay and d.delay == delay
    # x(k+1) = Phi x + Gamma b1, the buffer shifts, the new command enters the last slot
    Phi, Gamma = d.discrete.Phi, d.discrete.Gamma
    assert np.array_equal(Phi[:n, :n], d.undelayed.Phi) and np.array_equal(Phi[:n, n], d.undelayed.Gamma[:, 0])
    assert np.array_equal(Phi[n:, n:], np.eye(delay, k=1)) and Gamma[-1, 0] == 1 and not Gamma[:-1].any()
    # the characteristic polynomial (repeated poles at z = 0 are ill-conditioned as eigenvalues)
    want = np.poly(np.array([np.exp(p * d.sample_time) for p in d.spec.poles] + [0.0] * delay))
    assert np.allclose(np.poly(Phi - Gamma @ d.L), want, atol=1e-9)
    # unit static gain from r to F with the delay (python-control's closed loop)
    assert float(control.dcgain(d.to_control().closed_loop)) == pytest.approx(1.0, rel=1e-9)
    # the AOB: zero process noise and zero gain on the buffer; the plant's part is the DARE's
    assert not d.kalman_gain[n:n + delay].any()
    Pn = sl.solve_discrete_are(d.Phi_a.T, d.C_a.T, d.Q + 1e-30 * np.eye(len(d.Q)), d.R)
    K = Pn @ d.C_a.T / ((d.C_a @ Pn @ d.C_a.T).item() + d.R)
    assert np.allclose(d.kalman_gain, K, rtol=1e-6, atol=1e-9)


def test_the_papers_design_made_for_three_samples_meets_the_goal():
    """Designed for d = 3 and run with 3: PM >= 45 deg and GM >= 6 dB, MFE within 15 % of the
    delay-free design's; the plain design run with 3 samples has PM about 21 deg."""
    aware = hcsynth.design(hcsynth.load_spec(DELAY3))
    plain = hcsynth.design(hcsynth.load_spec(PLAIN3))
    free = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    mg = aware.margins_with_delay(3)
    assert mg.phase_margin_deg >= 45 and mg.gain_margin_db >= 6
    assert mg.phase_margin_deg == pytest.approx(aware.margins.phase_margin_deg, abs=1e-6)
    mfe = {k: hcsynth.metrics(hcsynth.simulate(d), d.spec.simulation.reference)["mfe_n"]
           for k, d in (("aware", aware), ("free", free))}
    assert abs(mfe["aware"] - mfe["free"]) <= 0.15 * mfe["free"]
    assert 20 < plain.margins_with_delay(3).phase_margin_deg < 22
    # python-control on the plain loop with three samples of delay agrees
    L = control.series(control.ss(plain.undelayed.Phi, plain.undelayed.Gamma, plain.undelayed.C, 0, 1e-3),
                       plain.to_control().controller) * control.tf([1], [1, 0, 0, 0], 1e-3)
    mg = plain.margins_with_delay(3)
    at = complex(L(np.exp(1j * mg.gain_crossover_rad_s * 1e-3)))
    assert abs(at) == pytest.approx(1.0, abs=1e-6)
    assert 180 + np.degrees(np.angle(at)) == pytest.approx(mg.phase_margin_deg, abs=1e-6)


def test_time_varying_gain_with_a_buffer_converges_to_the_steady_state_one():
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2},
                    observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying"})
    ctrl = reference(d)
    ctrl.init(0.5)
    for _ in range(20000):
        ctrl.step(0.5, 0.5)
    K = np.array([ctrl.K[f"K{i}"] for i in range(d.order + 1)])
    assert np.allclose(K, d.kalman_gain[:, 0], rtol=1e-8, atol=1e-12)


def test_a_designed_loop_with_under_one_sample_of_delay_margin_warns():
    from hcsynth.cli.report import warnings_for

    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2},
                    observer={"Qx": 1e-6, "Qp": 100.0, "R": 0.005})
    assert d.margins.delay_margin_samples < 1
    assert any("is under one sample: one more sample of loop delay than designed for (2)" in w
               for w in warnings_for(d))
    assert not d.margins_with_delay(3).phase_margin_deg > 0 or not d.loop(plant=d.undelayed, delay=3).stable()


def test_lr_of_an_ill_conditioned_design_is_the_exact_one_and_the_loop_tracks():
    """Issue 21's x149: cond(I - Phi + Gamma L) = 3.4e11; CasADi's default solve gave 0.0786."""
    d = design(parse_spec(X149, source="<x149>"))
    dp, und = d.discrete, d.undelayed
    # closed form Lr = Delta(1) / N(1): the placed characteristic polynomial (delta form: the
    # eigenvalues of Phi - I - Gamma L are z - 1) over the plant numerator at z = 1 (Rosenbrock)
    delta1 = float(np.real(np.prod(-np.linalg.eigvals(dp.Phi_minus_I - dp.Gamma @ d.L))))
    N1 = float(np.linalg.det(np.block([[-und.Phi_minus_I, und.Gamma], [-und.C, np.zeros((1, 1))]])))
    assert d.Lr == pytest.approx(delta1 / N1, rel=1e-6)
    assert d.Lr == pytest.approx(52.936290572832918, rel=1e-12)  # 50-digit arithmetic (mpmath) on the same matrices
    assert Oracle(d, dp).static_gain() == pytest.approx(1.0, rel=1e-7)


def test_a_design_whose_static_gain_is_not_one_is_refused(monkeypatch):
    import hcsynth.control.design as dm

    monkeypatch.setattr(dm, "reference_gain", lambda *a: 0.0786)
    with pytest.raises(HcsynthError, match="static gain from r to F is .* not 1"):
        design(parse_spec(X149, source="<x149>"))


@pytest.mark.parametrize("gamma", [1e-9, 1e-10])
def test_an_ill_conditioned_placement_is_refused(gamma, tmp_path):
    d = spec_dict(contact={"model": "kelvin_boltzmann", "K": 1000.0, "eta": 100.0, "gamma": gamma},
                  design={"poles": [-5.0, -5.0, -25.0]})
    p = spec_file(tmp_path, d)
    for cmd in ("design", "generate"):
        args = [cmd, p] + (["-o", tmp_path / "out"] if cmd == "generate" else [])
        one_line_exit_2(args, "design.poles" if gamma == 1e-9 else "observer")
    assert not (tmp_path / "out").exists()


def test_the_coefficients_are_the_grid_designs_and_lerp_between_them(scheduled_design):
    """Each scheduled coefficient, read back as the program term it multiplies, is the grid
    design's own at a grid force, the straight line between two neighbours inside, and the
    end design outside the grid (or for a non-finite scheduling variable)."""
    d = scheduled_design
    model = lower(d, "double")
    sched = model.program.schedule
    grid = [g.spec.force for g in d.schedule]
    progs = [program(g) for g in d.schedule]

    def term_values(p):  # every coefficient of the grid program, in the order of the merged one
        return [t.coef for a in p.assigns for t in a.terms]

    merged = [t for a in model.program.assigns for t in a.terms]
    for i, f in enumerate(grid):
        c = _coefficients(d, f)
        got = [c[t.a] if t.a in c else t.coef for t in merged]
        assert got == term_values(progs[i])  # exactly the design at that force
    f, lo, hi = 7.5, term_values(progs[1]), term_values(progs[2])
    c = _coefficients(d, f)
    frac = (f - 5.0) / 5.0
    for t, a, b in zip(merged, lo, hi):
        if t.a in c:
            assert c[t.a] == pytest.approx(a + frac * (b - a), rel=1e-12, abs=1e-18)
    for outside, end in ((0.1, 0), (-5.0, 0), (float("nan"), 0), (1e9, 3), (float("inf"), 3)):
        assert _coefficients(d, outside) == _coefficients(d, grid[end])
    assert len(sched.names) == len(set(sched.tables))  # a table is never printed twice


def test_a_coarse_schedule_is_warned_with_a_point_to_add(tmp_path):
    spec = yaml.safe_load(SCHED.read_text())
    spec["operating_point"]["schedule"] = [2.0, 20.0]
    p = tmp_path / "coarse.yaml"
    p.write_text(yaml.safe_dump(spec))
    code, out, err = run_cli("design", p)
    assert code == 0 and "too coarse between 2 and 20 N" in err and "add a point near" in err


def test_a_schedule_with_the_time_varying_gain_is_refused(tmp_path):
    d = spec_dict(operating_point={"force": 5.0, "schedule": [2.0, 5.0]},
                  observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying"})
    p = tmp_path / "tv.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and "operating_point.schedule" in err and "time_varying" in err


def test_a_law_whose_linearization_ignores_the_force_needs_no_tables(tmp_path):
    """Kelvin-Boltzmann is linear: every grid design is the same, so the controller carries no
    schedule (and compiles: no zero-size tables), and every frozen point has the same margins."""
    spec = yaml.safe_load((EXAMPLES / "paper-kb-p5.yaml").read_text())
    spec["operating_point"]["schedule"] = [1.0, 5.0, 12.0]
    spec["codegen"] = {"precision": "float"}
    p = tmp_path / "kb.yaml"
    p.write_text(yaml.safe_dump(spec))
    d = design(load_spec(p))
    assert lower(d).program.schedule is None
    code, out, err = run_cli("verify", p, "--json")
    assert code == 0 and json.loads(out)["ok"], err
    code, out, err = run_cli("design", p, "--json")
    pms = {round(q["phase_margin_deg"], 9) for q in json.loads(out)["schedule"]["frozen"]["points"]}
    assert len(pms) == 1


@pytest.mark.parametrize("model,poles", [("hunt_crossley", None), ("kelvin_boltzmann", None), ("qlv", None),
                                         ("hunt_crossley", [-40.0, -60.0])])
@pytest.mark.parametrize("force", [2.0, 5.0, 20.0])
def test_the_filter_pole_is_the_sampled_plants_zero_from_scipy(model, poles, force):
    """1 - c is the zero in (0, 1) of scipy's ZOH of G(s) = (lambda_tilde s + K_tilde) / den(s),
    and close to exp(-K_tilde/lambda_tilde Ts)."""
    d = make_design(model, poles, design={"reference_filter": "plant_zero"},
                    operating_point={"force": force})
    (c,) = d.reference_filter
    num, den = scipy.signal.cont2discrete((d.plant.num, d.plant.den), d.sample_time, method="zoh")[:2]
    zeros = np.roots(np.trim_zeros(np.ravel(num), "f"))
    inside = [z.real for z in zeros if abs(z.imag) < 1e-12 and 0 < z.real < 1]
    assert len(inside) == 1
    assert 1.0 - c == pytest.approx(inside[0], rel=1e-10)
    lin = d.linearization
    assert c == pytest.approx(-math.expm1(-lin.K_tilde / lin.lambda_tilde * d.sample_time), rel=1e-3)


@pytest.mark.parametrize("force", [5.0, 20.0])
def test_the_filtered_step_is_the_placed_poles_alone(force):
    """Through the filter, the nominal step response is that of Lr N(z) c z / ((z - zeta) Delta(z))
    with the zero zeta divided out of N analytically (scipy's state-feedback transfer function,
    not the program): it rises without overshoot at 20 N, where the unfiltered loop overshoots."""
    spec = load_spec(EXAMPLES / "hc-p5-scheduled.yaml").replace(schedule=None, force=force)
    d = design(spec)
    (c,) = d.reference_filter
    zeta = 1.0 - c
    A = d.discrete.Phi - d.discrete.Gamma @ d.L
    num, den = scipy.signal.ss2tf(A, d.discrete.Gamma * d.Lr, d.discrete.C, np.zeros((1, 1)))
    num = np.trim_zeros(np.ravel(num), "f")
    quot, rem = np.polydiv(num, [1.0, -zeta])
    assert abs(rem[-1]) < 1e-12 * np.max(np.abs(num))  # the zero is the plant's: N(z) = (z - zeta) quot(z)
    steps = 4000
    # c z quot(z) / Delta(z): the filter's pole cancelled against the zero
    want = scipy.signal.dlsim((np.polymul([c, 0.0], quot), np.ravel(den), d.sample_time), np.ones(steps))[1][:, 0]
    got = _linear_step(d, steps)
    assert np.max(np.abs(got - want)) < 1e-9
    assert got[-1] == pytest.approx(1.0, abs=1e-3)
    assert np.max(got) <= 1.0 + 1e-9  # real placed poles: no overshoot once the zero is cancelled
    # the double pole at -5 rad/s alone: 1 - (1 + 5t) exp(-5t) rises 10-90 % in 3.358/5 s (README: 0.67 s)
    t10, t90 = (np.argmax(got >= lvl) * d.sample_time for lvl in (0.1, 0.9))
    assert t90 - t10 == pytest.approx(3.358 / 5.0, rel=0.02)
    raw = _linear_step(design(load_spec(EXAMPLES / "hc-p5-scheduled-unfiltered.yaml").replace(
        schedule=None, force=force)), steps)
    if force == 20.0:
        assert np.max(raw) > 1.05  # the zero at -2.6 rad/s, slower than the poles: over 5 %


def test_the_scheduled_filter_follows_the_reference_not_the_estimate():
    """With schedule_on: estimate, the loop's coefficients follow xa0 and the filter's
    coefficient r: one sample from rf = 3 N with r = 15 N and xa0 = 3 N moves rf by
    c(15 N) (15 - 3), c(15 N) halfway between the 10 and 20 N designs' own gains."""
    d = design(load_spec(SCHED))
    ctl = PythonController(lower(d, "double"))
    ctl.init(3.0)
    ctl.step(3.0, 15.0)
    c10, c20 = (g.reference_filter[0] for g in d.schedule[2:])
    assert ctl.filtered_reference == pytest.approx(3.0 + 0.5 * (c10 + c20) * 12.0, rel=1e-12)
    on_estimate = ctl.scheduled_coefficients(3.0, 15.0)
    on_reference = ctl.scheduled_coefficients(15.0, 15.0)
    sched = ctl.model.program.schedule
    for name, var in zip(sched.names, sched.on):
        if var == "r":
            assert on_estimate[name] == on_reference[name]
        else:
            assert var == "xa0"
    assert sched.on.count("r") == 1 and sched.variables == ("xa0", "r")


@pytest.mark.parametrize("design_part,contact,why", [
    ({"poles": [-5.0, -5.0], "reference_filter": "yes"}, None, "design.reference_filter"),
    ({"poles": [-5.0, -5.0], "reference_filter": "plant_zero"}, {"model": "elastic", "K": 2000.0},
     "design.reference_filter"),
    # the tissue zero K_tilde/lambda_tilde ~ 1e7 rad/s is beyond 1 kHz: no sampled zero in (0, 1)
    ({"poles": [-5.0, -5.0], "reference_filter": "plant_zero"},
     {"model": "hunt_crossley", "K": 2000.0, "lambda": 0.001, "beta": 1.23}, "design.reference_filter"),
])
def test_a_filter_that_cannot_be_is_refused_naming_the_field(design_part, contact, why, tmp_path):
    d = spec_dict(design=design_part)
    if contact is not None:
        d["contact"] = contact
        d["simulation"] = {"tissue": contact}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("design", f)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and why in err and "Traceback" not in err


def test_design_places_the_poles_and_the_loop_holds_the_force():
    d = make_design("qlv")
    assert d.order == 3
    placed = np.linalg.eigvals(d.discrete.Phi - d.discrete.Gamma @ np.atleast_2d(d.L))
    want = np.exp(np.array([-5.0, -5.0, -25.0]) * d.sample_time)
    assert np.allclose(np.sort_complex(placed), np.sort_complex(want), atol=1e-6)
    tr = simulate(d)
    assert abs(tr.F[-1] - d.spec.simulation.reference.final) < 1e-3
    assert tr.faults == 0


def test_design_refuses_an_equilibrium_far_outside_anything_measured(tmp_path):
    from conftest import spec_dict

    kb = {"model": "kelvin_boltzmann", "K": 4e-6, "eta": 2333.0, "gamma": 17.85}  # the degenerate fit
    d = spec_dict(contact=kb, design={"poles": [-5.0, -5.0, -25.0]})
    p = tmp_path / "far.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and "operating_point.force" in err and "half a metre" in err
    d = spec_dict(contact={"model": "hunt_crossley", "K": 2000.0, "lambda": 4e4, "beta": 1.23},
                  operating_point={"force": 5.0, "indentation_max": 0.005})  # x_s = 7.66 mm
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and "operating_point.indentation_max" in err and "7.665 mm" in err


# --- design.motion: an internal model of periodic surface motion (issue 26, item 4)

MOTION = EXAMPLES / "motion"


def _independent(d, tones_hz, weights):
    """The augmented model written from docs/method.md: plant, active state, a rotation pair a
    tone whose first state enters where the active state does; the filter gain from scipy's DARE."""
    dp, ts = d.discrete, d.sample_time
    n = dp.Phi.shape[0]
    m = n + 1 + 2 * len(tones_hz)
    Pa = np.zeros((m, m))
    Pa[:n, :n] = dp.Phi
    Pa[:n, n] = dp.Gamma[:, 0]
    Pa[n, n] = 1.0
    for i, f in enumerate(tones_hz):
        j, th = n + 1 + 2 * i, 2 * math.pi * f * ts
        Pa[j:j + 2, j:j + 2] = [[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]]
        Pa[:n, j] = dp.Gamma[:, 0]
    Ga = np.vstack([dp.Gamma, np.zeros((m - n, 1))])
    Ca = np.hstack([dp.C, np.zeros((1, m - n))])
    ob = d.spec.observer
    Q = np.diag([ob.Qx] * n + [ob.Qp] + [w for w in weights for _ in (0, 1)])
    P = sl.solve_discrete_are(Pa.T, Ca.T, Q, np.array([[ob.R]]))
    K = P @ Ca.T / (Ca @ P @ Ca.T + ob.R)
    La = np.hstack([d.L, [[1.0]]] + [np.array([[1.0, 0.0]])] * len(tones_hz))
    return Pa, Ga, Ca, K, La


class _TextbookAOB:
    """The AOB of ``mats`` (:func:`_independent`) sample by sample: predict, correct, control,
    the command clamped to +-50 (limits.u_max) and predicted with."""

    def __init__(self, d, mats):
        self.d, (self.Pa, self.Ga, self.Ca, self.K, self.La) = d, mats
        self.xa, self.u = np.zeros(self.Pa.shape[0]), 0.0

    def init(self, y0):
        self.xa[0] = y0

    def step(self, y, r):
        xp = self.Pa @ self.xa + self.Ga[:, 0] * self.u
        self.xa = xp + self.K[:, 0] * (y - self.Ca[0] @ xp)
        self.u = min(50.0, max(-50.0, float(self.d.Lr * r - self.La[0] @ self.xa)))
        return self.u


def _loop(d, mats, amp, f, T):
    """The HC tissue on a surface a sin(2 pi f t), the AOB above, the closed-form axis."""
    N = int(round(T / d.sample_time))
    t = np.arange(N) * d.sample_time
    xs, vs = amp * np.sin(2 * math.pi * f * t), amp * 2 * math.pi * f * np.cos(2 * math.pi * f * t)
    return t, hc_surface_loop(d, xs, vs, (0.5 / 2000.0) ** (1 / 1.23) + xs[0], vs[0], N, _TextbookAOB(d, mats))


def test_the_internal_model_is_the_one_its_definition_gives():
    d = hcsynth.design(hcsynth.load_spec(EXAMPLES / "hc-p5-heartbeat-model.yaml"))
    m = d.spec.motion
    Pa, Ga, Ca, K, La = _independent(d, m.tones_hz, m.tone_weights)
    assert d.Phi_a.shape == (9, 9) and np.allclose(d.Phi_a, Pa, rtol=0, atol=1e-15)
    assert np.allclose(d.Phi_a_minus_I, Pa - np.eye(9), rtol=1e-9, atol=1e-18)
    assert np.allclose(d.kalman_gain, K, rtol=1e-7, atol=1e-12)
    assert np.array_equal(d.L_aug, La)
    assert m.tone_weights == pytest.approx((1e-8, 1e-8 / 4, 1e-8 / 9))


def test_a_modelled_tone_is_rejected_as_an_independent_loop_says():
    """1 mm at 1.2 Hz on the delay-robust observer: the tool's simulate (the lowered step)
    equals the independent loop's forces, and the hold error falls by orders of magnitude."""
    d = hcsynth.design(hcsynth.load_spec(MOTION / "robust-tone-model.yaml"))
    tr = hcsynth.simulate(d)
    t, F = _loop(d, _independent(d, (1.2,), (1e-6,)), 0.001, 1.2, 10.0)
    assert np.max(np.abs(tr.F - F)) < 1e-8
    plain = hcsynth.simulate(hcsynth.design(hcsynth.load_spec(MOTION / "robust-tone.yaml")))
    ref = d.spec.simulation.reference
    assert metrics(tr, ref)["hold_rms_error_n"] < 1e-2 * metrics(plain, ref)["hold_rms_error_n"]


@pytest.mark.parametrize("plain, modelled, ratio", [("robust-tone", "robust-tone-model", 1 / 5),
                                                    ("paper-heartbeat", "heartbeat-model", 1 / 4)])
def test_issue_26_goal_the_motion_model_keeps_the_margins_and_cuts_the_hold_error(plain, modelled, ratio):
    """Robust observer (Qp = 1e-6): 1 mm at 1.2 Hz, hold error at most 1/5 of the same design
    without the model; the heartbeat-like motion with three harmonics modelled: at most 1/4; the
    model keeps PM >= 45 deg and GM >= 6 dB (eigenvalue-checked margins of the design)."""
    a = hcsynth.design(hcsynth.load_spec(MOTION / f"{plain}.yaml"))
    b = hcsynth.design(hcsynth.load_spec(MOTION / f"{modelled}.yaml"))
    assert a.spec.observer == b.spec.observer and a.spec.simulation == b.spec.simulation and not a.tones
    ref = a.spec.simulation.reference
    ea = metrics(hcsynth.simulate(a), ref)["hold_rms_error_n"]
    eb = metrics(hcsynth.simulate(b), ref)["hold_rms_error_n"]
    assert eb <= ratio * ea, (eb, ea)
    assert b.margins.stable and b.margins.phase_margin_deg >= 45.0 and b.margins.gain_margin_db >= 6.0


@pytest.mark.parametrize("over, why", [({"observer": {"gain": "time_varying"}}, "time_varying"),
                                       ({"operating_point": {"schedule": [2.0, 5.0, 10.0]}}, "schedule")])
def test_the_motion_model_is_refused_where_it_is_not_available(over, why):
    spec = hcsynth.load_spec(EXAMPLES / "hc-p5-heartbeat-model.yaml")
    data = spec.as_mapping()
    for k, v in over.items():
        data[k].update(v)
    with pytest.raises(DesignError) as e:
        hcsynth.design(hcsynth.spec_from_dict(data))
    assert e.value.field == "design.motion" and why in str(e.value)


@pytest.mark.parametrize("motion, field", [({"frequencies": []}, "design.motion.frequencies"),
                                           ({"frequencies": [200.0], "harmonics": 3}, "design.motion.frequencies[0]"),
                                           ({"frequencies": [1.0, 2.0], "harmonics": 2}, "design.motion.frequencies"),
                                           ({"frequencies": [1.0], "harmonics": 9}, "design.motion.harmonics"),
                                           ({"frequencies": [1.0], "Q": 0.0}, "design.motion.Q")])
def test_bad_motion_keys_name_their_field(motion, field):
    from hcsynth.errors import SpecError

    spec = hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml")
    with pytest.raises(SpecError) as e:
        spec.replace(motion=motion)
    assert e.value.field == field, str(e.value)
