"""hcsynth/analysis/schedule.py: a scheduled controller frozen at a force, and its loops."""

import json
import numpy as np
import pytest

from hcsynth import design, load_spec, simulate
from hcsynth.analysis.schedule import frozen_loop
from hcsynth.control.margins import loop_margins
from hcsynth.physics.linearize import linearize

from conftest import EXAMPLES, run_cli


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


def test_the_frozen_controller_at_a_grid_force_has_that_designs_margins(scheduled_design):
    """Read off the lowered program, the frozen controller's loop equals the grid design's own
    loop (built from its matrices): the same margins to rounding."""
    d = scheduled_design
    for g in d.schedule:
        a = loop_margins(frozen_loop(d, g.spec.force, 1))
        b = g.margins_with_delay(1)
        assert a.phase_margin_deg == pytest.approx(b.phase_margin_deg, abs=1e-9)
        assert a.gain_margin_db == pytest.approx(b.gain_margin_db, abs=1e-9)
        assert a.delay_margin_samples == pytest.approx(b.delay_margin_samples, rel=1e-9)


def test_the_issue_goals_measured_with_the_tools(scheduled_design):
    d = scheduled_design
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


def test_the_batched_frozen_analysis_equals_each_samples_own_loop(scheduled_design):
    """The robustness analysis evaluates one compensator per sample in one batch; each
    sample's margins equal those of its frozen loop analysed alone."""
    d = scheduled_design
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


def test_the_frozen_compensators_of_many_forces_are_each_forces_own_bit_for_bit(scheduled_design):
    """frozen_compensators runs the program once on arrays (the linear analysis of a robustness
    run); each lane equals the scalar run of the program at that force, to the last bit, on and
    off the grid and outside it."""
    from hcsynth.analysis.schedule import _double_model, frozen_compensators, program_compensator, split_compensator
    from hcsynth.backends.python import PythonController

    d = scheduled_design
    model = _double_model(d)
    forces = np.array([0.5, 2.0, 3.7, 5.0, 9.99, 10.0, 14.2, 20.0, 31.0])
    M, K, La = frozen_compensators(d, forces)
    for i, f in enumerate(forces):
        coeffs = PythonController(model).scheduled_coefficients(np.float64(f))
        T = np.array(program_compensator(model.program, {k: float(v) for k, v in coeffs.items()}, float)).T
        m1, k1, la1 = split_compensator(T, 0.0, -1.0)
        assert np.array_equal(M[i], m1) and np.array_equal(K[i], k1) and np.array_equal(La[i], la1), f
