"""Delay-aware design: the command buffer in the design model, its poles, the AOB over it,
the goal on the paper's design, the mismatch margins, the generated buffer."""

import math

import control
import numpy as np
import pytest
import scipy.linalg as sl

import hcsynth
from hcsynth.cli.report import design_json

from conftest import EXAMPLES, make_design, reference, run_cli, spec_dict

DELAY3 = EXAMPLES / "hc-p5-delay3.yaml"
PLAIN3 = EXAMPLES / "hc-p5-plain-delay3.yaml"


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


def test_delay_poles_from_the_spec():
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2}, design={"poles": [-5.0, -5.0],
                                                                                  "delay_poles": [-300.0, -400.0]})
    placed = np.sort(np.linalg.eigvals(d.discrete.Phi - d.discrete.Gamma @ d.L).real)
    want = np.sort([math.exp(-5e-3), math.exp(-5e-3), math.exp(-0.3), math.exp(-0.4)])
    assert np.allclose(placed, want, atol=1e-6)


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


def test_design_reports_the_mismatch_and_the_true_loop():
    j = design_json(hcsynth.design(hcsynth.load_spec(DELAY3)))
    assert j["delay_samples"] == 3 and j["true_delay_samples"] == 3 and j["true_loop_margins"] is None
    assert set(j["delay_mismatch_margins"]) == {"2", "4"}
    assert j["delay_mismatch_margins"]["4"]["phase_margin_deg"] < j["margins"]["phase_margin_deg"] < \
        j["delay_mismatch_margins"]["2"]["phase_margin_deg"]
    p = design_json(hcsynth.design(hcsynth.load_spec(PLAIN3)))
    assert p["true_loop_margins"]["phase_margin_deg"] == pytest.approx(21.0, abs=0.1)
    code, out, err = run_cli("design", PLAIN3)
    assert code == 0 and "with the true delay of 3 samples" in out and "design for the delay" in err


def test_the_generated_buffer_holds_the_applied_commands_exactly():
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 3}, limits={"u_max": 0.4})
    ctrl = reference(d)
    ctrl.init(0.5)
    applied = []
    for k in range(400):
        applied.append(ctrl.step(0.5 + 0.001 * k, 5.0))
    n = d.plant.order
    assert [ctrl.state[f"xa{n + i}"] for i in range(3)] == applied[-3:]  # saturated commands, bit for bit
    assert max(abs(u) for u in applied) == 0.4
    before = dict(ctrl.state)
    ctrl.step(float("nan"), 5.0)
    assert ctrl.state == before  # a non-finite sample leaves the buffer unchanged


@pytest.mark.parametrize("gain,precision,target", [("time_varying", "float", "c"), ("steady_state", "float", "eigen"),
                                                   ("time_varying", "double", "eigen")])
def test_delay_designs_compile_equal_to_the_reference(gain, precision, target):
    obs = {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": gain}
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2}, observer=obs,
                    simulation={"delay_samples": 2})
    for c in hcsynth.verify(d, (target,), precision):
        assert c.ok and c.max_abs_diff == 0.0, c


def test_time_varying_gain_with_a_buffer_converges_to_the_steady_state_one():
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2},
                    observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying"})
    ctrl = reference(d)
    ctrl.init(0.5)
    for _ in range(20000):
        ctrl.step(0.5, 0.5)
    K = np.array([ctrl.K[f"K{i}"] for i in range(d.order + 1)])
    assert np.allclose(K, d.kalman_gain[:, 0], rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("where,value,allowed", [
    ("robot", -1, "an integer number of samples >= 0"),
    ("robot", 1.5, "an integer number of samples >= 0"),
    ("robot", 2000, "at most 32 samples"),
    ("robot", 33, "at most 32 samples"),
    ("simulation", -2, "an integer number of samples >= 0"),
    ("simulation", 101, "at most 100 samples"),
])
def test_bad_delays_exit_2_naming_the_field(where, value, allowed, tmp_path):
    import yaml

    d = spec_dict()
    if where == "robot":
        d["robot"] = {"velocity_damping": 0.05, "delay_samples": value}
    else:
        d["simulation"] = {"delay_samples": value}
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("design", p)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{where}.delay_samples: found" in err and allowed in err


def test_a_delay_of_more_than_one_second_is_refused():
    with pytest.raises(hcsynth.SpecError, match="robot.delay_samples: found 30; allowed: at most 25 samples"):
        make_design(sample_time=0.04, robot={"velocity_damping": 0.05, "delay_samples": 30})
    with pytest.raises(hcsynth.SpecError, match="design.delay_poles"):
        make_design(robot={"velocity_damping": 0.05, "delay_samples": 2},
                    design={"poles": [-5.0, -5.0], "delay_poles": [-300.0]})


def test_compare_shows_the_delay_and_the_margins_with_it():
    code, out, err = run_cli("compare", EXAMPLES / "paper-hc-p5.yaml", DELAY3, PLAIN3)
    assert code == 0, err
    rows = {line.split()[0]: line for line in out.splitlines()[2:]}
    assert " 3/3 " in rows["hc_p5_delay3"] and " 0/3 " in rows["hc_p5_plain_delay3"]
    assert rows["hc_p5_plain_delay3"].split()[-2] == "21.01" and " hunt_crossley " in rows["hc_p5_delay3"]
    d = hcsynth.design(hcsynth.load_spec(PLAIN3))  # the last column: the disk margin of the loop with its true delay
    assert float(rows["hc_p5_plain_delay3"].split()[-1]) == pytest.approx(d.margins_with_delay(3).disk.alpha, abs=5e-4)


def test_the_readme_delay_claims_hold():
    aware = hcsynth.design(hcsynth.load_spec(DELAY3))
    free = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    mfe = [hcsynth.metrics(hcsynth.simulate(d), d.spec.simulation.reference)["mfe_n"] for d in (aware, free)]
    assert round(100 * (mfe[0] / mfe[1] - 1), 1) == 1.1
    assert round(aware.margins_with_delay(2).phase_margin_deg, 1) == 67.1
    assert round(aware.margins_with_delay(4).phase_margin_deg, 1) == 49.7
    per_sample = [free.margins_with_delay(k).phase_margin_deg for k in range(6)]
    assert all(13.5 < a - b < 14.5 for a, b in zip(per_sample, per_sample[1:5]))
    assert not free.loop(plant=free.undelayed, delay=5).stable()


def test_a_designed_loop_with_under_one_sample_of_delay_margin_warns():
    from hcsynth.cli.report import warnings_for

    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2},
                    observer={"Qx": 1e-6, "Qp": 100.0, "R": 0.005})
    assert d.margins.delay_margin_samples < 1
    assert any("is under one sample: one more sample of loop delay than designed for (2)" in w
               for w in warnings_for(d))
    assert not d.margins_with_delay(3).phase_margin_deg > 0 or not d.loop(plant=d.undelayed, delay=3).stable()
