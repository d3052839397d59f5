"""hcsynth/tuning/search.py: deterministic for a seed, every candidate on the same draws, the
winner's numbers what an independent robustness run of the written spec measures, only design
knobs moved, an infeasible search refused with its closest candidate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcsynth import SpecError, certify, design, load_spec, robustness, tune
from hcsynth.robust.report import Requirement
from hcsynth.tuning.search import violation

from conftest import EXAMPLES


def _small(delays=(0,)):
    """The robust example, cut to what a test can afford: 2 s loops, no delay (where its own
    design is stable on every draw: the search starts feasible)."""
    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")
    u = spec.as_mapping()["uncertainty"]
    u["robot"]["delay_samples"] = {"dist": "choice", "values": list(delays)}
    return spec.replace(simulation={"duration": 2.0}, uncertainty=u)


KW = dict(budget=8, starts=2, samples=24, fresh_samples=48, engine="numpy", seed=5)


@pytest.fixture(scope="module")
def tuned():
    return tune(_small(), require=["p_unstable<=0", "phase_margin_deg.p5>=30"], **KW)


def test_the_winner_meets_every_requirement_on_an_independent_run_of_its_spec(tuned):
    res = tuned
    assert res.spec is not None and res.best.feasible
    fresh = robustness(res.spec, samples=48, seed=KW["seed"] + 1, engine="numpy").summary  # what robustness says of it
    for r in res.requirements:
        assert r.holds(fresh)
        assert r.measured(fresh) == r.measured(res.fresh)
    same = robustness(res.spec, samples=24, seed=KW["seed"], engine="numpy").summary  # the common draws it was scored on
    assert Requirement("rise_time_s.p95<=0").measured(same) == pytest.approx(res.best.objective, rel=1e-12)


def test_the_force_limit_is_required_unless_a_requirement_says_otherwise(tuned):
    assert [r.text for r in tuned.requirements] == ["p_unstable<=0", "phase_margin_deg.p5>=30", "p_force_limit<=0"]
    assert tuned.fresh["p_force_limit"] == 0.0
    loose = tune(_small(), require=["p_force_limit<=0.5"], **{**KW, "budget": 1, "starts": 1})
    assert [r.text for r in loose.requirements] == ["p_force_limit<=0.5"]


def test_a_maximized_objective_ranks_the_largest_first():
    res = tune(_small(), require=["p_unstable<=0"], objective="phase_margin_deg.p5", maximize=True,
               free=["Qp"], **{**KW, "budget": 6})
    feasible = [c.objective for c in res.trace if c.feasible]
    assert len(set(feasible)) > 1 and res.best.objective == max(feasible)
    assert res.settings["maximize"] is True
    from hcsynth.tuning.output import tune_json, tuned_text

    assert "# objective: maximize phase_margin_deg.p5 " in tuned_text(res, "hcsynth tune ...")
    assert tune_json(res, "t.yaml")["maximize"] is True
    low = tune(_small(), require=["p_unstable<=0"], objective="phase_margin_deg.p5", free=["Qp"], **{**KW, "budget": 6})
    assert low.best.objective == min(c.objective for c in low.trace if c.feasible) < res.best.objective


def test_only_design_knobs_move(tuned):
    allowed = ("design.poles", "observer.Qx", "observer.Qp", "observer.R", "contact.")
    changed = tuned.settings["changed"]
    assert changed and all(k.startswith(allowed) for k in changed), changed
    assert tuned.spec.uncertainty == _small().uncertainty and tuned.spec.simulation == _small().simulation


def test_the_search_is_deterministic_for_a_seed_and_scores_on_common_draws(tuned):
    again = tune(_small(), require=["p_unstable<=0", "phase_margin_deg.p5>=30"], **KW)
    assert [(c.stage, c.objective, c.values) for c in again.trace] == [(c.stage, c.objective, c.values) for c in tuned.trace]
    assert all(np.array_equal(a.x, b.x) for a, b in zip(again.trace, tuned.trace))
    assert len(tuned.trace) == KW["budget"] and tuned.trace[0].start == 0 and tuned.trace[-1].start == KW["starts"]
    assert tuned.trace[0].feasible and tuned.best.objective <= tuned.trace[0].objective  # never worse than the input
    explored = [c for c in tuned.trace if c.start == 0]
    assert len(explored) == max(KW["starts"], int(KW["budget"] * 0.3))
    # a candidate stopped by the linear screen fails a requirement the linear analysis measures, and
    # ran no closed loop: its numbers are those of a linear-only robustness run of its spec
    from hcsynth.tuning.knobs import apply

    screened = [c for c in tuned.trace if c.stage == "linear"]
    assert screened and all(c.objective is None and c.violation > 1.0 for c in screened)
    c = screened[0]
    lin = robustness(apply(tuned.knobs, _small(), c.x), samples=24, seed=KW["seed"], engine="numpy", analysis="linear").summary
    assert c.values["p_unstable<=0"] == lin["p_unstable"]
    assert c.values["phase_margin_deg.p5>=30"] == lin["metrics"]["phase_margin_deg"]["p5"]
    # the first candidate is the spec's own design, scored as robustness scores it
    own = robustness(_small(), samples=24, seed=KW["seed"], engine="numpy", analysis="linear").summary
    assert tuned.trace[0].values["p_unstable<=0"] == own["p_unstable"]


def test_a_search_that_cannot_meet_a_requirement_writes_nothing_and_names_the_closest():
    res = tune(_small(), require=["rise_time_s.p95<=0.001"], **dict(KW, budget=4, starts=1))
    assert res.spec is None and res.best is None and res.closest is not None
    from hcsynth.tuning.output import infeasible_text

    text = infeasible_text(res)
    assert "rise_time_s.p95<=0.001" in text and f"candidate {res.closest.index}" in text


def test_certified_is_asked_of_the_finalists_and_holds_on_its_own():
    res = tune(_small(), require=["p_unstable<=0", "certified"], **dict(KW, budget=3, starts=1))
    assert res.spec is not None and res.certificate["verdict"] == "proved"
    assert certify(design(res.spec), bounds=False).verdict == "proved"


def test_violation_is_zero_when_a_requirement_holds_and_grows_with_the_gap():
    le, ge = Requirement("p_unstable<=0.1"), Requirement("phase_margin_deg.p5>=30")
    assert violation(le, 0.1) == 0.0 and violation(ge, 31.0) == 0.0
    assert violation(le, 0.3) == pytest.approx(2.0, rel=1e-6) and violation(ge, 15.0) == pytest.approx(0.5, rel=1e-6)
    assert violation(le, None) > 1e5 and violation(ge, math.nan) > 1e5


def test_on_a_dask_cluster_each_start_is_a_task_and_the_result_is_the_same():
    """Two workers on 127.0.0.1 (started and stopped here), one task a pattern search: the same
    trace, in order, and winner."""
    kw = dict(KW, budget=4, starts=2)
    here = tune(_small(), require=["p_unstable<=0"], **kw)
    there = tune(_small(), require=["p_unstable<=0"], workers=2, **kw)
    assert [(c.index, c.start, c.stage, c.objective) for c in there.trace] == \
        [(c.index, c.start, c.stage, c.objective) for c in here.trace]
    assert there.spec == here.spec and there.best.index == here.best.index


def test_the_pattern_search_polls_every_level_of_a_discrete_knob_and_never_a_point_twice():
    """On a made-up score (no design): the delay knob's best level is two levels away behind a
    worse one, which a neighbour-only poll would not pass; the poles' coordinate descends to its
    minimum; no point is evaluated twice."""
    from hcsynth.tuning import knobs as kn
    from hcsynth.tuning.search import Candidate, Problem, pattern_search

    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")
    ks, _ = kn.knobs(spec, ["delay", "Qp"])
    score = {0: 3.0, 1: 5.0, 2: 4.0, 3: 0.5, 4: 6.0, 5: 7.0}

    class Made(Problem):
        def evaluate(self, x, index, start):
            v = score[int(round(x[1]))] + (x[0] + 5.0) ** 2  # x: log10 Qp, the delay's level
            return Candidate(index, start, np.array(x), "closed loop", v, {}, 0.0)

    problem = Made(spec, ks, [], Requirement("rise_time_s.p95<=0"), 1, 0, "numpy")
    first = problem.evaluate(kn.read(ks, spec), 0, 0)
    out = pattern_search(problem, first, 200, 1, 1)
    best = min(out, key=Candidate.rank)
    assert int(round(best.x[1])) == 3 and best.x[0] == pytest.approx(-5.0, abs=0.02)
    keys = [tuple(np.round(c.x, 12)) for c in out]
    assert len(keys) == len(set(keys)) and tuple(np.round(first.x, 12)) not in keys


def test_after_a_move_the_pattern_search_polls_the_next_coordinate_not_the_first_again():
    """A made-up score that improves a little with every step down of log10 Qp (the first
    coordinate) and much at delay level 3 (the second): the second is polled right after the
    first move, so the big gain is found before the small ones are used up."""
    from hcsynth.tuning import knobs as kn
    from hcsynth.tuning.search import Candidate, Problem, pattern_search

    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")
    ks, _ = kn.knobs(spec, ["delay", "Qp"])

    class Made(Problem):
        def evaluate(self, x, index, start):
            v = 1e-3 * x[0] + (0.0 if int(round(x[1])) == 3 else 1.0)
            return Candidate(index, start, np.array(x), "closed loop", v, {}, 0.0)

    problem = Made(spec, ks, [], Requirement("rise_time_s.p95<=0"), 1, 0, "numpy")
    first = problem.evaluate(kn.read(ks, spec), 0, 0)
    out = pattern_search(problem, first, 12, 1, 1)
    moves = [c.x.tolist() for c in out]
    assert moves[0][1] == 0.0 and moves[0][0] != first.x[0]  # the first poll: Qp up (worse), then down
    k = next(i for i, c in enumerate(out) if c.rank() < first.rank())  # the first move, on Qp
    assert out[k].x[1] == 0.0 and out[k + 1].x[1] != 0.0  # then the delay's levels, not Qp again
    assert any(int(round(c.x[1])) == 3 for c in out[k + 1:k + 6])


def test_with_certified_required_a_design_unstable_at_a_corner_of_the_box_is_not_simulated():
    """The corners screen: the spec's own design over 0-2 samples of delay is unstable at a
    corner of its box (certify refutes it there); the candidate stops at stage 'corners', its
    note giving the corner's spectral radius, which certify's counterexample does not exceed."""
    from hcsynth.analysis.certify import corner_radius

    spec = _small(delays=(0, 1, 2))
    rho = corner_radius(design(spec))
    cert = certify(design(spec), bounds=False)
    assert rho > 1.0 and cert.verdict == "refuted" and cert.counterexample["spectral_radius"] <= rho * (1 + 1e-9)
    res = tune(spec, require=["certified"], free=["Qp"], **dict(KW, budget=1, starts=1))  # the spec's own first
    c = res.trace[0]
    assert c.stage == "corners" and c.objective is None and f"{rho:.6g}" in c.note and res.spec is None


def test_the_committed_tuned_example_meets_what_its_header_says():
    """examples/tuning/robust-hc-p5-tuned.yaml, written by the README's tune command: only design
    knobs differ from its input, and the first 2000 of the 10,000 fresh draws its header reports
    (seed 1: each sample depends on the seed and its index alone) meet every requirement again;
    the box's corners are stable (certify's first points), and the header says proved."""
    from hcsynth.analysis.certify import corner_radius

    box = load_spec(EXAMPLES / "tuning" / "robust-hc-p5-box.yaml")
    path = EXAMPLES / "tuning" / "robust-hc-p5-tuned.yaml"
    tuned = load_spec(path)
    assert tuned.uncertainty == box.uncertainty and tuned.contact == box.contact
    assert tuned.simulation == box.simulation and tuned.limits == box.limits
    head = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
    assert any(ln.startswith("# certificate: proved") for ln in head)
    s = robustness(tuned, samples=2000, seed=1).summary
    for text in ("p_unstable<=0", "rise_time_s.p95<=0.8", "overshoot_n.p95<=0.3", "phase_margin_deg.p5>=35"):
        assert Requirement(text).holds(s), (text, Requirement(text).measured(s))
    assert corner_radius(design(tuned)) < 1.0


def test_the_measured_population_examples_are_what_the_readme_says():
    """examples/tuning/zwick-*.yaml: the population is identify's fit of the measured tests; the
    median specimen's design is refuted by certify, on FF1_1B; the hand-made design on FF1_1B
    and the one tuned from it are proved (the scheduled one tuned from the median design: its
    header says proved, and its box's corners are stable), and on the first 2000 of their fresh
    draws (seed 1) all three have no unstable draw, no overshoot and phase_margin_deg.p5 >= 45."""
    import yaml

    from conftest import zwick_dir
    from hcsynth.identify.population import study

    base = EXAMPLES / "tuning"
    law, entries, left = study(sorted(zwick_dir().glob("*.csv")), "qlv").population("qlv")
    assert law == "qlv" and not left and entries == yaml.safe_load((base / "zwick-qlv-tissues.yaml").read_text())
    median, hand = load_spec(base / "zwick-population.yaml"), load_spec(base / "zwick-stiffest.yaml")
    ff1_1b = next(e["contact"] for e in entries if e["source"] == "FF1_1B.csv")
    assert hand.contact.params == {k: v for k, v in ff1_1b.items() if k != "model"}
    cert = certify(design(median), bounds=False)
    assert cert.verdict == "refuted" and cert.counterexample["tissue"]["K"] == ff1_1b["K"]
    ce = cert.counterexample
    assert (ce["force_n"], ce["robot_gain"], ce["delay_samples"]) == pytest.approx((0.3, 1.3, 2))
    assert 0.003 <= robustness(median, samples=1000, seed=0).summary["p_unstable"] <= 0.005  # README: 0.4 %
    checked = [hand]
    for name in ("zwick-tuned.yaml", "zwick-stiffest-tuned.yaml"):
        path = base / name
        tuned = load_spec(path)
        assert any(ln.startswith("# certificate: proved") for ln in path.read_text().splitlines())
        assert tuned.uncertainty == median.uncertainty and tuned.simulation == median.simulation
        checked.append(tuned)
    rise = []
    for spec in checked:
        if spec.schedule:  # zwick-tuned's scheduled design takes certify 10 s: its corners (certify's first points) here
            from hcsynth.analysis.certify import corner_radius

            assert corner_radius(design(spec)) < 1.0
        else:
            assert certify(design(spec), bounds=False).verdict == "proved"
        s = robustness(spec, samples=2000, seed=1).summary
        for text in ("p_unstable<=0", "p_overshoot<=0", "phase_margin_deg.p5>=45", "p_force_limit<=0"):
            assert Requirement(text).holds(s), (spec.source, text, Requirement(text).measured(s))
        rise.append(s["metrics"]["rise_time_s"]["p95"])
    # the README's table (10,000 fresh draws; the first 2000 of them here): 0.66, 1.81 and 0.43 s
    assert rise[2] < 0.45 < rise[0] < 0.7 < 1.7 < rise[1] < 1.9, rise


def test_the_specs_own_requirements_bind_the_search():
    """requirements: in the spec are the search's too (those a robustness run measures, before
    --require's); a dossier requirement on the command line is refused."""
    spec = _small().replace(requirements=[{"id": "SR-1", "require": "rise_time_s.p95<=0.001"}, "verified"])
    res = tune(spec, require=[], **dict(KW, budget=2, starts=1))
    assert res.spec is None and [r.text for r in res.requirements][:1] == ["rise_time_s.p95<=0.001"]
    assert "verified" not in [r.text for r in res.requirements]
    with pytest.raises(SpecError, match="hcsynth report"):
        tune(_small(), require=["misra_clean"], **dict(KW, budget=1, starts=1))
