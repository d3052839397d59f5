"""Gain scheduling (issue 16): the interpolated controller against its grid designs, the
compiled code against the reference, the frozen-point margins, the measured goals."""

import json

import numpy as np
import pytest
import yaml

from hcsynth import design, load_spec, lower, simulate
from hcsynth.backends.python import PythonController
from hcsynth.control.margins import loop_margins
from hcsynth.analysis.schedule import frozen_loop
from hcsynth.lower.program import program
from hcsynth.physics.linearize import linearize

from conftest import EXAMPLES, run_cli, spec_dict

SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


@pytest.fixture(scope="module")
def d():
    return design(load_spec(SCHED))


def _coefficients(d, sigma, precision="double"):
    return PythonController(lower(d, precision)).scheduled_coefficients(lower(d, precision).numeric.scalar(sigma))


def test_the_coefficients_are_the_grid_designs_and_lerp_between_them(d):
    """Each scheduled coefficient, read back as the program term it multiplies, is the grid
    design's own at a grid force, the straight line between two neighbours inside, and the
    end design outside the grid (or for a non-finite scheduling variable)."""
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


def test_the_frozen_controller_at_a_grid_force_has_that_designs_margins(d):
    """Read off the lowered program, the frozen controller's loop equals the grid design's own
    loop (built from its matrices): the same margins to rounding."""
    for g in d.schedule:
        a = loop_margins(frozen_loop(d, g.spec.force, 1))
        b = g.margins_with_delay(1)
        assert a.phase_margin_deg == pytest.approx(b.phase_margin_deg, abs=1e-9)
        assert a.gain_margin_db == pytest.approx(b.gain_margin_db, abs=1e-9)
        assert a.delay_margin_samples == pytest.approx(b.delay_margin_samples, rel=1e-9)


@pytest.mark.parametrize("target", ["c", "eigen"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_compiled_scheduled_controller_equals_the_reference_bit_for_bit(target, precision):
    code, out, err = run_cli("verify", SCHED, "--target", target, "--precision", precision, "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["ok"] and all(c["max_abs_diff"] == 0.0 and c["faults_equal"] for c in rep["comparisons"])


def test_the_issue_goals_measured_with_the_tools(d):
    code, out, err = run_cli("design", SCHED, "--json")
    assert code == 0, err
    sch = json.loads(out)["schedule"]
    frozen = sch["frozen"]
    assert frozen["delay_samples"] == 1 and frozen["points"][0]["force_n"] == 2.0 and frozen["points"][-1]["force_n"] == 20
    assert min(p["phase_margin_deg"] for p in frozen["points"]) >= 45.0  # the goal: PM >= 45 deg from 2 to 20 N
    assert [p["force_n"] for p in sch["points"]] == [2.0, 5.0, 10.0, 20.0] and sch["coarse"] == []
    # the unscheduled 5 N design made for the same delay: far less at 20 N (same plant, same delay)
    single = design(load_spec(EXAMPLES / "hc-p5-20n-delay1-designed.yaml"))
    from hcsynth.control.plant import continuous_plant, discretize

    p20 = discretize(continuous_plant(linearize(single.spec.contact, 20.0), 0.05), 1e-3)
    assert 8.0 < loop_margins(single.loop(plant=p20, delay=1)).phase_margin_deg < 10.0  # "9 deg" (docs)
    plain = design(load_spec(EXAMPLES / "hc-p5-20n-delay1.yaml"))  # made without the delay: unstable above 18.6 N

    def margins_at(force):
        pl = discretize(continuous_plant(linearize(plain.spec.contact, force), 0.05), 1e-3)
        return loop_margins(plain.loop(plant=pl, delay=1))

    assert margins_at(18.55).stable and margins_at(18.55).phase_margin_deg > 0 and not margins_at(18.65).stable
    # one more sample of delay at 20 N: the unscheduled design unstable (PM -29 deg), the scheduled one 41 deg
    assert not loop_margins(single.loop(plant=p20, delay=2)).stable
    assert 40 < loop_margins(frozen_loop(d, 20.0, 2)).phase_margin_deg < 42
    # the p = 5 design at 20 N, without the reference filter, overshoots this step by 11 % on its own
    unfiltered = load_spec(EXAMPLES / "hc-p5-scheduled-unfiltered.yaml")
    at20 = simulate(design(unfiltered.replace(schedule=None, force=20.0)))
    assert 0.10 < (at20.F.max() - 20.0) / 19.5 < 0.12
    # the 0.5 -> 20 N step with one sample of delay settles with an overshoot under 5 % of the step (the
    # goal; 1.1 %, README); the same schedule without the filter overshoots 14 %; the 5 N design made
    # without the delay oscillates
    tr = simulate(d)
    assert np.std(tr.F[-1000:]) < 1e-3 and abs(tr.F[-1] - 20.0) < 1e-3 and tr.faults == 0
    assert 0.010 < (tr.F.max() - 20.0) / 19.5 < 0.012
    raw = simulate(design(unfiltered))
    assert 0.135 < (raw.F.max() - 20.0) / 19.5 < 0.145
    bad = simulate(design(load_spec(EXAMPLES / "hc-p5-20n-delay1.yaml")))
    assert np.std(bad.F[-1000:]) > 1.0


def test_robustness_over_the_force_range_finds_no_unstable_sample(tmp_path):
    code, out, err = run_cli("robustness", SCHED, "--json", "--require", "p_unstable<=0")  # 1000, as the README
    assert code == 0, err
    rep = json.loads(out)
    assert rep["p_unstable"] == 0.0 and rep["metrics"]["phase_margin_deg"]["min"] > 45.0


def test_the_engine_runs_scheduled_controllers_as_the_numpy_batch():
    from hcsynth.robust.chunk import run_chunk

    spec = load_spec(SCHED)
    c = run_chunk(spec, 0, 16, engine="c", linear=False)
    n = run_chunk(spec, 0, 16, engine="numpy", linear=False)
    assert np.allclose(c["mfe_n"], n["mfe_n"], rtol=0, atol=1e-9)
    assert np.array_equal(c["faults"], n["faults"])


def test_a_coarse_schedule_is_warned_with_a_point_to_add(tmp_path):
    spec = yaml.safe_load(SCHED.read_text())
    spec["operating_point"]["schedule"] = [2.0, 20.0]
    p = tmp_path / "coarse.yaml"
    p.write_text(yaml.safe_dump(spec))
    code, out, err = run_cli("design", p)
    assert code == 0 and "too coarse between 2 and 20 N" in err and "add a point near" in err


BAD = {
    "unsorted": ([5.0, 2.0, 10.0], "operating_point.schedule[1]"),
    "repeated": ([2.0, 5.0, 5.0, 10.0], "operating_point.schedule[2]"),
    "non-positive": ([0.0, 5.0, 10.0], "operating_point.schedule[0]"),
    "not-covering": ([6.0, 10.0], "operating_point.schedule"),
    "too-many": ([1.0 + i for i in range(65)], "operating_point.schedule"),
    "one-point": ([5.0], "operating_point.schedule"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_schedules_exit_2_naming_the_field(case, tmp_path):
    values, field = BAD[case]
    d = spec_dict(operating_point={"force": 5.0, "schedule": values})
    p = tmp_path / f"{case}.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and f": {field}: " in err and len(err.strip().splitlines()) == 1, err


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


def test_the_readme_step_comparison_meets_the_goal_in_one_plot(tmp_path):
    """The README's compare: the scheduled controller's overshoot under 5 % of the 0.5 -> 20 N
    step, the unfiltered one's above, the 5 N design made without the delay oscillating; one plot."""
    from test_cli_more import png_ok

    png = tmp_path / "steps.png"
    specs = [EXAMPLES / f"{n}.yaml" for n in ("hc-p5-scheduled", "hc-p5-scheduled-unfiltered",
                                              "hc-p5-20n-delay1-designed", "hc-p5-20n-delay1")]
    code, out, err = run_cli("compare", *specs, "--json", "--plot", png)
    assert code == 0, err
    rows = {r["name"]: r for r in json.loads(out)["rows"]}
    assert rows["hc_p5_sched"]["overshoot_n"] / 19.5 < 0.05
    assert rows["hc_p5_sched_unfiltered"]["overshoot_n"] / 19.5 > 0.05
    assert rows["hc_p5_20n_delay1"]["overshoot_n"] > 19.5  # the oscillation grows past twice the set-point
    png_ok(png)
    # a scheduled row's margins are the worst frozen-point ones design names, not the 5 N design's
    _, des, _ = run_cli("design", specs[0], "--json")
    frozen = json.loads(des)["schedule"]["frozen"]
    assert rows["hc_p5_sched"]["phase_margin_deg"] == frozen["worst_phase_margin"]["phase_margin_deg"]
    assert rows["hc_p5_sched"]["gain_margin_db"] == frozen["worst_gain_margin"]["gain_margin_db"]
    assert rows["hc_p5_sched"]["schedule_n"] == [2.0, 5.0, 10.0, 20.0] and rows["hc_p5_20n_delay1"]["schedule_n"] is None
    assert rows["hc_p5_sched"]["phase_margin_deg"] < json.loads(des)["margins"]["phase_margin_deg"]


def test_the_batched_frozen_analysis_equals_each_samples_own_loop(d):
    """The robustness analysis evaluates one compensator per sample in one batch; each
    sample's margins equal those of its frozen loop analysed alone."""
    from hcsynth.control.margins import Loops, margins_batch
    from hcsynth.control.plant import discrete_plants
    from hcsynth.analysis.schedule import frozen_compensator
    from hcsynth.physics.linearize import linearize_batch
    from hcsynth.analysis.true_loop import POINTS, linear_analysis
    from hcsynth.robust.sampling import draw_samples

    spec = load_spec(SCHED)
    smp = draw_samples(spec.uncertainty, np.arange(12))
    got = linear_analysis(d, smp)
    lin = linearize_batch("hunt_crossley", {k: smp.tissue[k] for k in ("K", "lambda", "beta")}, smp.final,
                          str(smp.damping_exponent[0]))
    Phi, Gamma = discrete_plants(lin, smp.velocity_damping, d.sample_time)
    C = np.eye(Phi.shape[1])[0]
    for i in range(12):
        M, K, La = frozen_compensator(d, float(smp.final[i]))
        one = Loops(M=M, K=K, La=La, Phi=Phi[i:i + 1], Gamma=Gamma[i:i + 1], C=C, ts=d.sample_time,
                    gain=smp.gain[i:i + 1], delay=smp.delay_samples[i:i + 1])
        m = margins_batch(one, points=POINTS)[0]
        assert got["phase_margin_deg"][i] == pytest.approx(m.phase_margin_deg, abs=1e-9)
        assert got["gain_margin_db"][i] == pytest.approx(m.gain_margin_db, abs=1e-9)
        assert got["linear_stable"][i] == (one.spectral_radius(np.ones(1))[0] < 1.0)
    assert len(set(np.round(got["phase_margin_deg"], 6))) == 12  # twelve different loops, not one repeated
