"""hcsynth/robust/run.py, chunk.py and summary.py: a robustness run, its chunks and its summary."""

from __future__ import annotations

import control
import json
import math
import numpy as np
import pytest
import yaml

import hcsynth
from hcsynth.robust.chunk import run_chunk
from hcsynth.robust.run import robustness
from hcsynth.robust.sampling import draw_samples

from conftest import EXAMPLES, run_cli
from helpers import robust_spec


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


def test_linear_analysis_is_python_controls_closed_loop():
    """A sample's stability and delay margin, against python-control's closed loop of the true
    plant (true tissue linearized at the sample's set-point), gain and delay."""
    from hcsynth.control.plant import continuous_plant, discretize
    from hcsynth.physics.laws import Contact
    from hcsynth.physics.linearize import linearize
    from hcsynth.analysis.true_loop import linear_analysis

    spec = hcsynth.load_spec(ROBUST)
    d = hcsynth.design(spec)
    samples = draw_samples(spec.uncertainty, np.arange(12))
    lin = linear_analysis(d, samples)
    D = d.to_control().controller
    for i in range(12):
        tis = Contact("hunt_crossley", {k: float(samples.tissue[k][i]) for k in ("K", "lambda", "beta")})
        dp = discretize(continuous_plant(linearize(tis, float(samples.final[i])), float(samples.velocity_damping[i])),
                        d.sample_time)
        G = control.ss(dp.Phi, dp.Gamma, dp.C, 0.0, d.sample_time)
        delay = int(samples.delay_samples[i])
        L = float(samples.gain[i]) * control.series(G, D)
        if delay:
            L = L * control.tf([1.0], [1.0] + [0.0] * delay, d.sample_time)
        stable = bool(np.all(np.abs(control.poles(control.feedback(L, 1))) < 1.0))
        assert stable == bool(lin["linear_stable"][i]), i
        if stable:
            extra = int(np.floor(lin["delay_margin_samples"][i]))
            L2 = L * control.tf([1.0], [1.0] + [0.0] * (extra + 1), d.sample_time)
            assert not np.all(np.abs(control.poles(control.feedback(L2, 1))) < 1.0), i


def test_chunking_does_not_change_the_result():
    spec = hcsynth.load_spec(ROBUST)
    whole = run_chunk(spec, 0, 12, "c")
    parts = [run_chunk(spec, a, b, "c") for a, b in ((0, 5), (5, 6), (6, 12))]
    for k, v in whole.items():
        joined = np.concatenate([p[k] for p in parts])
        assert np.array_equal(v, joined, equal_nan=v.dtype.kind == "f"), k


def test_noise_and_bias_are_reproduced_by_the_worst_spec(tmp_path):
    p = robust_spec(tmp_path, sensor={"noise_std": {"dist": "uniform", "low": 0.0, "high": 0.05},
                                      "bias": {"dist": "normal", "mean": 0.0, "std": 0.02}})
    worst = tmp_path / "w.yaml"
    code, out, err = run_cli("robustness", p, "--samples", "16", "--engine", "c", "--json", "--emit-worst", worst)
    assert code == 0, err
    s = json.loads(out)
    w = hcsynth.load_spec(worst)
    assert w.simulation.noise_std > 0 and w.simulation.sensor_bias != 0
    m = hcsynth.metrics(hcsynth.simulate(hcsynth.design(w)), w.simulation.reference)
    assert m["mfe_n"] == pytest.approx(s["worst"]["metrics"]["mfe_n"], rel=1e-12)


def test_population_members_keep_their_damping_exponent_and_measured_depth(tmp_path):
    """Issue 28 items 2-3 and issue 21: two Hunt-Crossley members with different damping
    exponents are each simulated with their own (the result does not depend on the file's
    order), the emitted worst spec keeps its exponent and reproduces the sample, and samples
    that press a member deeper than it was measured are counted (n_extrapolated, a
    requirement)."""
    import dataclasses

    from hcsynth.physics.linearize import linearize
    from hcsynth.physics.laws import Contact
    from hcsynth.robust import report as rep

    a = {"contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23,
                     "damping_exponent": "beta_minus_1"}, "indentation_max_m": 0.02}
    b = {"contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23},
         "indentation_max_m": 0.009}
    runs = {}
    for name, pop in (("ab", [a, b]), ("ba", [b, a])):
        (tmp_path / "pop.yaml").write_text(yaml.safe_dump(pop))
        p = robust_spec(tmp_path, tissue={"population": "pop.yaml"}, robot={"delay_samples": 0, "gain": 1.0},
                        reference={"final": {"dist": "uniform", "low": 2.0, "high": 12.0}})
        spec = hcsynth.load_spec(p).replace(simulation={"duration": 1.5})  # the step at 0.5 s and a second after
        runs[name] = (spec, robustness(spec, samples=40, engine="numpy"))
    spec, res = runs["ab"]
    per = res.per_sample
    assert set(per["damping_exponent"]) == {"beta", "beta_minus_1"}
    d = hcsynth.design(spec)
    for entry in (a, b):  # each sample equals its own member simulated alone
        c = Contact(entry["contact"]["model"], {k: v for k, v in entry["contact"].items()
                                                if k in ("K", "lambda", "beta")},
                    entry["contact"].get("damping_exponent", "beta"))
        sel = np.nonzero(per["damping_exponent"] == c.damping_exponent)[0]
        i = int(sel[0])
        ref = dataclasses.replace(spec.simulation.reference, final=float(per["final_n"][i]))
        m = hcsynth.metrics(hcsynth.simulate(d, tissue=c, reference=ref), ref)
        assert per["mfe_n"][i] == pytest.approx(m["mfe_n"], rel=1e-9)
        # the extrapolation count: x_s at the set-point against the member's measured depth
        for j in sel:
            x_s = linearize(c, float(per["final_n"][j])).x_s
            assert per["x_s_m"][j] == pytest.approx(x_s, rel=1e-9)
            assert per["extrapolated"][j] == (x_s > entry["indentation_max_m"])
    n = int(np.count_nonzero(per["extrapolated"]))
    assert 0 < n < 40 and res.summary["n_extrapolated"] == n
    assert "n_extrapolated" in rep.text(res.summary)
    assert not rep.Requirement("n_extrapolated<=0").holds(res.summary)
    # the file's order does not matter: the same members give the same distribution of outcomes
    other = runs["ba"][1].per_sample
    for de in ("beta", "beta_minus_1"):
        mine, theirs = per["damping_exponent"] == de, other["damping_exponent"] == de
        f_mine, f_theirs = per["final_n"][mine], other["final_n"][theirs]
        for f in sorted(set(f_mine) & set(f_theirs)):
            assert per["mfe_n"][mine][f_mine == f][0] == pytest.approx(other["mfe_n"][theirs][f_theirs == f][0],
                                                                      rel=1e-9)
    # the worst spec keeps the member's damping exponent and reproduces the sample
    w = res.summary["worst"]
    ws = hcsynth.spec_from_dict(rep.worst_spec(spec, res.summary), source="<worst>")
    assert ws.simulation.tissue.damping_exponent == str(per["damping_exponent"][w["index"]])
    m = hcsynth.metrics(hcsynth.simulate(hcsynth.design(ws)), ws.simulation.reference)
    assert m["mfe_n"] == pytest.approx(per["mfe_n"][w["index"]], rel=1e-9)


def test_the_worst_sample_is_a_failure_when_there_is_one(tmp_path):
    """Issue 21: --emit-worst emitted the largest MFE, a stable sample on a run with unstable ones.
    Failures rank first (linearly unstable by spectral radius); --worst-by picks another key."""
    from conftest import EXAMPLES, run_cli

    from hcsynth import load_spec, robustness

    from hcsynth.robust.summary import worst_index

    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")
    res = robustness(spec, samples=60, engine="c")
    per, w = res.per_sample, res.summary["worst"]
    unstable = ~per["linear_stable"]
    assert unstable.any() and not per["linear_stable"][w["index"]]
    assert per["spectral_radius"][w["index"]] == np.max(per["spectral_radius"][unstable])
    assert worst_index(per, "mfe_n") == int(np.nanargmax(per["mfe_n"]))
    assert worst_index(per, "phase_margin_deg") == int(np.nanargmin(per["phase_margin_deg"]))
    assert robustness(spec, samples=60, engine="c", worst_by="mfe_n").summary["worst"]["index"] == \
        int(np.nanargmax(per["mfe_n"]))
    # the command: the emitted spec is the unstable sample, run long enough to show its growth
    out = tmp_path / "w.yaml"
    code, text, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "60", "--engine", "c",
                              "--emit-worst", out)
    assert code == 0, err
    assert "linearly UNSTABLE (spectral radius" in text
    emitted = yaml.safe_load(out.read_text())
    assert emitted["simulation"]["delay_samples"] == per["delay_samples"][w["index"]]
    code, _, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--worst-by", "typo")
    assert code == 2


def test_a_linearly_unstable_worst_that_stayed_bounded_is_run_long_enough():
    from hcsynth import load_spec
    from hcsynth.analysis.true_loop import GROWTH_SHOWN
    from hcsynth.robust.report import worst_duration

    from conftest import EXAMPLES

    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")
    worst = {"metrics": {"linear_stable": False, "diverged": False, "spectral_radius": 1.001}}
    want = spec.simulation.reference.step_time + math.log(GROWTH_SHOWN) / math.log(1.001) * spec.sample_time
    assert worst_duration(spec, worst) == pytest.approx(want, rel=1e-5) and want > spec.simulation.duration
    worst["metrics"]["diverged"] = True  # it showed its divergence already
    assert worst_duration(spec, worst) == spec.simulation.duration


def test_robustness_over_the_force_range_finds_no_unstable_sample(tmp_path):
    code, out, err = run_cli("robustness", SCHED, "--json", "--require", "p_unstable<=0")  # 1000, as the README
    assert code == 0, err
    rep = json.loads(out)
    assert rep["p_unstable"] == 0.0 and rep["metrics"]["phase_margin_deg"]["min"] > 45.0


def test_the_linear_and_the_simulation_analyses_are_the_halves_of_both():
    """Issue 25 item 2: --analysis linear runs no closed loop and gives exactly the linear
    columns of a full run (verdict, spectral radius, every margin); --analysis simulation
    gives its closed-loop columns and its eigenvalue verdict, no margins; what a run does not
    measure is None in the summary, never 0."""
    from hcsynth.analysis.true_loop import margin_keys
    from hcsynth.robust.chunk import SIMULATED

    spec = hcsynth.load_spec(ROBUST)
    both = robustness(spec, samples=60, engine="c")
    lin = robustness(spec, samples=60, engine="c", analysis="linear")
    sim = robustness(spec, samples=60, engine="c", analysis="simulation")
    b, li, si = both.per_sample, lin.per_sample, sim.per_sample
    for k in ("linear_stable", "spectral_radius", "x_s_m", "extrapolated", *margin_keys()):
        assert np.array_equal(b[k], li[k], equal_nan=b[k].dtype.kind == "f"), k
    for k in ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n"):
        assert np.all(np.isnan(li[k])), k
        assert np.array_equal(b[k], si[k], equal_nan=True), k
    for k in ("diverged", "contact_loss", "force_limit", "saturated", "overshoot", "unstable", "linear_stable",
              "spectral_radius"):
        assert np.array_equal(b[k], si[k], equal_nan=b[k].dtype.kind == "f"), k
    for k in margin_keys():
        assert np.all(np.isnan(si[k])), k
    assert np.array_equal(li["unstable"], ~b["linear_stable"] & ~b["invalid"])
    s = lin.summary
    assert s["analysis"] == "linear" and s["disagreements"] is None
    assert s["p_unstable"] == pytest.approx(np.mean(~b["linear_stable"][~b["invalid"]]))
    for f in ("p_contact_loss", "p_force_limit", "p_saturated", "p_overshoot"):
        assert s[f] is None and s["confidence_95"][f] is None
        assert sim.summary[f] == both.summary[f]
    assert s["metrics"]["mfe_n"]["p95"] is None and s["metrics"]["phase_margin_deg"] == both.summary["metrics"][
        "phase_margin_deg"]
    assert sim.summary["metrics"]["phase_margin_deg"]["p95"] is None
    assert s["worst"]["index"] == both.summary["worst"]["index"] or not b["diverged"].any()
    assert s["worst"]["metrics"]["diverged"] is None and s["worst"]["metrics"]["mfe_n"] is None
    assert set(SIMULATED) >= {"mfe_n", "diverged"}


def test_an_analysis_that_does_not_measure_a_requirement_or_a_worst_key_refuses_it(tmp_path):
    code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--analysis", "linear", "--require", "mfe_n.p95<1")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "--require" in err, err
    code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--analysis", "simulation",
                             "--worst-by", "phase_margin_deg")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "worst_by" in err, err
    png = tmp_path / "r.png"
    code, out, err = run_cli("robustness", ROBUST, "--samples", "40", "--analysis", "linear", "--require",
                             "p_unstable<=1", "--require", "phase_margin_deg.p50>=0", "--plot", png, "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["analysis"] == "linear" and s["p_contact_loss"] is None and all(r["holds"] for r in s["requirements"])
    assert png.stat().st_size > 10000
    code, out, err = run_cli("robustness", ROBUST, "--samples", "40", "--analysis", "linear")
    assert code == 0 and "p_contact_loss   -        (not measured" in out and "MFE" not in out.split("worst")[1], out


@pytest.mark.parametrize("example", ["paper-el-p5", "paper-kb-p5", "paper-hc-p8", "qlv-p5", "hc-p5-delay3",
                                     "hc-p5-scheduled"])
def test_the_batched_linear_analysis_is_each_samples_own(example, monkeypatch):
    """Issue 25 item 1: the linear analysis of many drawn loops at once (one array of loops,
    shared or per-loop compensators, partial fractions, the robustness grid) gives each sample
    the numbers of its own analysis alone on the design report's dense grid, to 1e-9, on every
    law, with delays and a schedule."""
    from hcsynth.analysis import true_loop

    spec = hcsynth.load_spec(EXAMPLES / f"{example}.yaml").replace(uncertainty={
        "robot": {"gain": {"dist": "uniform", "low": 0.6, "high": 1.4},
                  "delay_samples": {"dist": "choice", "values": [0, 1, 2]}},
        "reference": {"final": {"dist": "uniform", "low": 2.0, "high": 15.0}}})
    d = hcsynth.design(spec)
    samples = draw_samples(spec.uncertainty, np.arange(12), "beta")
    together = true_loop.linear_analysis(d, samples)
    monkeypatch.setattr(true_loop, "POINTS", 8000)  # the per-loop path: loop_margins's grid
    for i in range(12):
        alone = true_loop.linear_analysis(d, samples, rows=np.array([i]))
        for k, v in together.items():
            a, b = v[i], alone[k][0]
            if isinstance(a, (bool, np.bool_)):
                assert a == b, (example, i, k)
            else:
                assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(b)), (example, i, k, a, b)
    assert together["linear_stable"].any()
    assert np.isfinite(together["phase_margin_deg"]).sum() >= 3


def test_a_both_run_reusing_a_linear_run_of_the_same_draws_gives_the_same_numbers():
    """What tuning does: screen on the linear analysis, then simulate without analysing again."""
    spec = hcsynth.load_spec(EXAMPLES / "robust-hc-p5.yaml")
    lin = robustness(spec, samples=40, seed=2, engine="numpy", analysis="linear")
    reused = robustness(spec, samples=40, seed=2, engine="numpy", linear=lin)
    fresh = robustness(spec, samples=40, seed=2, engine="numpy")
    assert reused.per_sample.keys() == fresh.per_sample.keys()
    for k, v in fresh.per_sample.items():
        assert np.array_equal(np.asarray(reused.per_sample[k]), np.asarray(v),
                              equal_nan=np.asarray(v).dtype.kind == "f"), k
    assert fresh.summary["p_unstable"] > 0  # the draws include unstable loops: the merged verdict is exercised
    strip = lambda s: {k: v for k, v in s.items() if k != "seconds"}  # noqa: E731
    assert strip(reused.summary) == strip(fresh.summary)
    quick = robustness(spec, samples=40, seed=2, engine="numpy", linear=lin, worst_reference=False).summary
    assert quick["worst"]["index"] == fresh.summary["worst"]["index"]  # the same worst, its metrics the batch's
    assert quick["worst"]["metrics"]["mfe_n"] == pytest.approx(fresh.summary["worst"]["metrics"]["mfe_n"], rel=1e-9)
    assert {k: v for k, v in quick.items() if k not in ("seconds", "worst")} == \
        {k: v for k, v in fresh.summary.items() if k not in ("seconds", "worst")}
    with pytest.raises(hcsynth.SpecError, match="same spec, samples and seed"):
        robustness(spec, samples=40, seed=3, engine="numpy", linear=lin)


def test_a_heart_rate_away_from_the_modelled_one_loses_most_of_the_rejection():
    """docs/method.md, "Motion rejection": heartbeat-model.yaml's rejection under a heart rate
    drawn 0.8-1.2 times the modelled one (examples/motion/heartbeat-drift.yaml): the median
    hold error has lost more than half of the model's gain and is still below the plain design's."""
    from hcsynth.sim.metrics import metrics

    motion = EXAMPLES / "motion"
    s = robustness(hcsynth.load_spec(motion / "heartbeat-drift.yaml"), samples=64).summary
    held = {}
    for name in ("heartbeat-model", "paper-heartbeat"):
        d = hcsynth.design(hcsynth.load_spec(motion / f"{name}.yaml"))
        held[name] = metrics(hcsynth.simulate(d), d.spec.simulation.reference)["hold_rms_error_n"]
    h = s["metrics"]["hold_rms_error_n"]
    assert h["count"] == 64 and h["min"] >= 0.9 * held["heartbeat-model"]
    # "most of the rejection is lost" (README): the median keeps more than half of what the model removed
    assert (held["heartbeat-model"] + held["paper-heartbeat"]) / 2 < h["p50"] < held["paper-heartbeat"]


def test_a_life_cycle_runs_on_both_engines_as_its_scalar_simulation():
    """A spec with a lifecycle: auto picks the C engine (it prints the modes lane-wise too); a drawn
    sample's closed loop on either engine is the scalar simulation's (its modes: approach, then
    contact)."""
    from hcsynth import load_spec
    from hcsynth.robust.chunk import run_chunk
    from hcsynth.sim.metrics import metrics
    from hcsynth.sim.simulate import simulate
    from hcsynth import design

    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml").replace(
        lifecycle={"approach_velocity": 0.01, "contact_force": 0.2, "loss_force": 0.05},
        simulation={"start": "free", "duration": 2.0}, uncertainty={"samples": 4})
    res = robustness(spec, engine="auto")
    assert res.summary["engine"] == "c"
    u = spec.as_mapping()["uncertainty"]
    u["robot"]["delay_samples"] = 0  # (a delayed loop's impact amplifies the two engines' last-bit pow difference)
    spec = spec.replace(uncertainty=u)
    for engine in ("c", "numpy"):
        one = run_chunk(spec, 0, 1, engine, linear=False)
        fixed = spec.replace(simulation={"tissue": {"model": "hunt_crossley", **{
            k: float(one[f"tissue.{k}"][0]) for k in ("K", "lambda", "beta")}}, "robot_gain": float(one["robot_gain"][0]),
            "delay_samples": int(one["delay_samples"][0]), "reference": {"final": float(one["final_n"][0])}})
        tr = simulate(design(fixed))
        m = metrics(tr, fixed.simulation.reference)
        for k in ("mfe_n", "peak_n", "final_error_n"):
            assert m[k] == pytest.approx(float(one[k][0]), rel=1e-9, abs=1e-12), (engine, k)
    assert tr.mode is not None and set(tr.mode) >= {1, 2}


def test_a_dask_task_holds_enough_samples_for_dasks_own_cost_to_stay_small():
    """Issue 25 item 4: a task holds TASK_S of work at a sample's estimated cost (so Dask's own
    ~3 ms a task stays near 5 % of it): a linear-only sample costs LINEAR_S, a closed loop its
    steps on its engine; within MIN_CHUNK and MAX_CHUNK; and four chunks a worker still balance
    a large run (bench prints the estimates beside what it measures)."""
    from hcsynth.robust.chunk import (LINEAR_S, LOOP_STEP_S, MAX_CHUNK, MIN_CHUNK, TASK_S, chunks,
                                      least_chunk)

    spec = hcsynth.load_spec(ROBUST)
    steps = spec.simulation.duration / spec.sample_time
    for s in (spec, spec.replace(simulation={"duration": 600.0}), spec.replace(simulation={"duration": 0.6})):
        steps = s.simulation.duration / s.sample_time
        for engine in ("c", "numpy"):
            for analysis, cost in (("linear", LINEAR_S), ("simulation", steps * LOOP_STEP_S[engine]),
                                   ("both", LINEAR_S + steps * LOOP_STEP_S[engine])):
                n = least_chunk(s, engine, analysis)
                assert MIN_CHUNK <= n <= MAX_CHUNK
                assert n * cost >= TASK_S or n == MAX_CHUNK  # enough work for Dask's cost to stay small
                assert (n - 1) * cost < TASK_S or n == MIN_CHUNK  # and no more: the chunks still balance
    for least in (MIN_CHUNK, 544, 1000):
        for samples in (1, 100, 2000, 65536):
            ranges = chunks(samples, 2, least)
            sizes = [b - a for a, b in ranges]
            assert ranges[0][0] == 0 and ranges[-1][1] == samples and all(x[1] == y[0] for x, y in zip(ranges, ranges[1:]))
            assert max(sizes) <= MAX_CHUNK and (len(ranges) == 1 or min(sizes[:-1]) >= min(least, MAX_CHUNK))
    assert len(chunks(2000, 2, least_chunk(spec, "c", "linear"))) == 2  # was 8 tasks of 250: 1.7 x slower here
    assert len(chunks(65536, 2, least_chunk(spec, "c", "simulation"))) == 32  # the bench's run: 16 tasks a worker
