"""The quasi-linear viscoelastic law (qlv): gamma dF/dt + F = K x^beta + eta d(x^beta)/dt,
checked against tight ODE solutions, closed forms and the other laws it contains."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hcsynth import identify as idf
from hcsynth.physics.axis import strain_input, transition
from hcsynth.physics.laws import Contact
from hcsynth.physics.linearize import linearize
from hcsynth.sim.simulate import Tissue, simulate

from conftest import CONTACTS, make_design

P = {k: v for k, v in CONTACTS["qlv"].items() if k != "model"}
QLV = Contact("qlv", P)


def _law_ode(p, x_of_t, xd_of_t):
    K, eta, gamma, beta = p["K"], p["eta"], p["gamma"], p["beta"]

    def f(s, F):
        x, xd = x_of_t(s), xd_of_t(s)
        return [(K * x**beta + eta * beta * x ** (beta - 1) * xd - F[0]) / gamma]
    return f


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


def test_linearization_is_the_closed_form_of_the_issue():
    for force in (0.5, 5.0, 20.0):
        lin = linearize(QLV, force)
        x_s = (force / P["K"]) ** (1 / P["beta"])
        slope = P["beta"] * x_s ** (P["beta"] - 1)
        assert lin.x_s == pytest.approx(x_s, rel=1e-12)
        assert lin.K_tilde == pytest.approx(P["K"] * slope, rel=1e-12)
        assert lin.lambda_tilde == pytest.approx(P["eta"] * slope, rel=1e-12)
        assert lin.lag == P["gamma"]


def test_the_simulated_tissue_matches_a_tight_ode_of_axis_and_law():
    """The axis xdd = U - Kv xd against the law, U held per sample: the strain's first-order
    hold against an ODE solver over a push-and-release command sequence."""
    ts, kv = 1e-3, 0.05
    tis = Tissue(QLV, kv, ts)
    s = tis.rest_state(0.5)
    U = np.concatenate([np.full(200, 2.0), np.full(300, -1.0), np.zeros(500)])
    xs, Fs = [s[0]], [tis.force(s)]
    for u in U:
        s = tis.advance(s, u)
        xs.append(s[0])
        Fs.append(tis.force(s))
    K, eta, gamma, beta = P["K"], P["eta"], P["gamma"], P["beta"]

    def f(tt, z):
        u = U[min(int(tt / ts), len(U) - 1)]
        x, xd, F = z
        return [xd, u - kv * xd, (K * x**beta + eta * beta * x ** (beta - 1) * xd - F) / gamma]

    z0 = [(0.5 / K) ** (1 / beta), 0.0, 0.5]
    t = np.arange(len(U) + 1) * ts
    sol = solve_ivp(f, (0, t[-1]), z0, t_eval=t, rtol=1e-11, atol=1e-13, max_step=ts / 4)
    assert np.max(np.abs(np.array(xs) - sol.y[0])) < 1e-9
    assert np.max(np.abs(np.array(Fs) - sol.y[2])) < 1e-6 * np.max(sol.y[2])


def test_the_strain_input_keeps_the_rest_and_the_kelvin_boltzmann_transition_is_untouched():
    E, e = transition(QLV, 0.05, 1e-3)
    assert E[2, 0] == 0.0 and E[2, 1] == 0.0 and e[2] == 0.0
    si = strain_input(QLV, 1e-3)
    x0 = (0.5 / P["K"]) ** (1 / P["beta"])
    g = x0 ** P["beta"]
    assert E[2, 2] * 0.5 + float(si(np.array([x0]), np.array([x0]))[0]) == pytest.approx(0.5, rel=1e-12)
    assert strain_input(Contact("kelvin_boltzmann", {"K": 1.0, "eta": 1.0, "gamma": 1.0}), 1e-3) is None
    assert g > 0


def test_design_places_the_poles_and_the_loop_holds_the_force():
    d = make_design("qlv")
    assert d.order == 3
    placed = np.linalg.eigvals(d.discrete.Phi - d.discrete.Gamma @ np.atleast_2d(d.L))
    want = np.exp(np.array([-5.0, -5.0, -25.0]) * d.sample_time)
    assert np.allclose(np.sort_complex(placed), np.sort_complex(want), atol=1e-6)
    tr = simulate(d)
    assert abs(tr.F[-1] - d.spec.simulation.reference.final) < 1e-3
    assert tr.faults == 0


def test_batch_lanes_of_qlv_tissues_equal_the_scalar_loop_bit_for_bit():
    from hcsynth.sim.batch import Lanes, run_lanes

    d = make_design("qlv")
    Pl = {"K": np.array([2000.0, 1500.0, 2500.0]), "eta": np.array([3000.0, 2000.0, 6000.0]),
          "gamma": np.array([0.5, 0.2, 1.5]), "beta": np.array([1.23, 1.5, 1.1])}
    lanes = Lanes(model="qlv", params=Pl, final=np.array([5.0, 3.0, 8.0]), delay=np.array([0, 1, 2]))
    res = run_lanes(d, lanes, duration=1.0, keep=range(3))
    ref = d.spec.simulation.reference
    for i in range(3):
        r = type(ref)(initial=ref.initial, final=float(lanes.final[i]), step_time=ref.step_time)
        tr = simulate(d, tissue=Contact("qlv", {k: float(v[i]) for k, v in Pl.items()}), reference=r,
                      duration=1.0, delay_samples=int(lanes.delay[i]))
        assert np.array_equal(res.kept[i]["F"], tr.F), i
        assert np.array_equal(res.kept[i]["u"], tr.u), i


def test_robustness_over_qlv_tissues_the_c_engine_equals_the_numpy_batch():
    """The C engine adds the strain input as the batch does (the tissue's pow is the vector
    library's there: equal to 1e-9 N, as for every law)."""
    from hcsynth.robust.chunk import run_chunk
    from hcsynth.spec import spec_from_dict

    from conftest import spec_dict

    spec = spec_from_dict(spec_dict(contact=dict(CONTACTS["qlv"]), design={"poles": [-5.0, -5.0, -0.6667]},
                                    simulation={"tissue": dict(CONTACTS["qlv"]), "duration": 2.0,
                                                "reference": {"initial": 0.5, "final": 5.0, "step_time": 0.5}},
                                    uncertainty={"tissue": {"gamma": {"dist": "uniform", "low": 0.2, "high": 1.0},
                                                            "beta": {"dist": "uniform", "low": 1.1, "high": 1.6}},
                                                 "samples": 24, "seed": 1}), source="<test>")
    c = run_chunk(spec, 0, 24, engine="c", linear=False)
    n = run_chunk(spec, 0, 24, engine="numpy", linear=False)
    for k in ("mfe_n", "std_n", "peak_n", "overshoot_n"):
        assert np.allclose(c[k], n[k], rtol=0, atol=1e-9), k
    assert np.array_equal(c["faults"], n["faults"]) and np.ptp(n["mfe_n"]) > 1e-3  # the lanes differ
