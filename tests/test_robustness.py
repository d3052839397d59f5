"""Robustness: the uncertainty block, reproducible draws, the C engine against the numpy batch
and the shipped controller, the linear analysis against python-control, Dask, the command."""

import json
import os
import signal
import socket
import threading
import time

import control
import numpy as np
import pytest
import yaml

import hcsynth
from hcsynth.robust.chunk import run_chunk
from hcsynth.robust.run import robustness
from hcsynth.rng import uniforms
from hcsynth.robust.sampling import draw_samples
from hcsynth.sim.batch import Lanes, run_lanes, table2_tissues

from conftest import EXAMPLES, ROOT, run_cli

ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def robust_spec(tmp_path, **unc):
    data = yaml.safe_load(ROBUST.read_text())
    data["uncertainty"].update(unc)
    p = tmp_path / "r.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("entry,field", [
    ({"robot": {"gain": {"dist": "gauss", "mean": 1, "std": 0.1}}}, "uncertainty.robot.gain.dist"),
    ({"robot": {"gain": {"dist": "uniform", "low": 1.3, "high": 0.7}}}, "uncertainty.robot.gain.high"),
    ({"sensor": {"bias": {"dist": "normal", "mean": 0, "std": -1}}}, "uncertainty.sensor.bias.std"),
    ({"robot": {"delay_samples": 1.5}}, "uncertainty.robot.delay_samples"),
    ({"robot": {"delay_samples": {"dist": "uniform", "low": 0, "high": 3}}}, "uncertainty.robot.delay_samples.dist"),
    ({"tissue": {"population": "missing.yaml"}}, "uncertainty.tissue.population"),
    ({"tissue": {"model": "hunt_crossley", "K": {"dist": "normal", "mean": 100, "std": 50}}}, "uncertainty.tissue.K"),
    ({"samples": 0}, "uncertainty.samples"),
    ({"typo": 1}, "uncertainty.typo"),
])
def test_bad_uncertainty_entries_exit_2_naming_the_field(entry, field, tmp_path):
    data = yaml.safe_load(ROBUST.read_text())
    data["uncertainty"].update(entry)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    t0 = time.monotonic()
    code, out, err = run_cli("robustness", p, "--samples", "2")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f": {field}:" in err, err
    assert time.monotonic() - t0 < 5


def test_draws_depend_on_seed_and_index_alone():
    unc = hcsynth.load_spec(ROBUST).uncertainty
    whole = draw_samples(unc, np.arange(0, 40))
    part = draw_samples(unc, np.arange(25, 31))
    for k in whole.tissue:
        assert np.array_equal(whole.tissue[k][25:31], part.tissue[k])
    assert np.array_equal(whole.gain[25:31], part.gain) and np.array_equal(whole.final[25:31], part.final)
    assert not np.array_equal(draw_samples(unc.__class__(**{**unc.__dict__, "seed": 1}), np.arange(40)).gain,
                              whole.gain)


def test_distributions_have_their_moments():
    from hcsynth.robust.sampling import draw
    from hcsynth.spec import Dist

    u = uniforms(3, 40, np.arange(200000))
    assert 0 < u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.005
    n = draw(Dist("normal", 2.0, 0.5), u)
    assert abs(n.mean() - 2.0) < 0.01 and abs(n.std() - 0.5) < 0.01
    ln = draw(Dist("lognormal", 3.0, 1.2), u)
    assert ln.min() > 0 and abs(ln.mean() - 3.0) < 0.03 and abs(ln.std() - 1.2) < 0.05
    c = draw(Dist("choice", values=(0.0, 1.0, 5.0)), u)
    assert set(np.unique(c)) == {0.0, 1.0, 5.0} and all(abs(np.mean(c == v) - 1 / 3) < 0.01 for v in (0, 1, 5))
    un = draw(Dist("uniform", 2.0, 20.0), u)
    assert 2.0 < un.min() and un.max() < 20.0


def _lanes(n=40, seed=3):
    rng = np.random.default_rng(seed)
    return Lanes(model="hunt_crossley", params=table2_tissues(n, seed=seed), final=rng.uniform(2, 20, n),
                 gain=rng.uniform(0.7, 1.3, n), delay=rng.integers(0, 3, n), bias=rng.normal(0, 0.02, n),
                 velocity_damping=rng.uniform(0.0, 0.5, n))


def test_c_engine_agrees_with_the_numpy_batch():
    """To 1e-9 N on every loop that stays stable; the same flags and fault bits there."""
    from hcsynth.robust.engine import run_lanes_c

    d = hcsynth.design(hcsynth.load_spec(ROBUST))
    lanes = _lanes()
    steps = int(round(d.spec.simulation.duration / d.sample_time))
    a, b = run_lanes_c(d, lanes, steps), run_lanes(d, lanes)
    calm = ~a.flags["diverged"] & ~b.flags["diverged"] & (b.metrics["overshoot_n"] < 0.2 * lanes.final)
    assert calm.sum() >= 10
    for k in ("overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n"):
        assert np.max(np.abs(a.metrics[k][calm] - b.metrics[k][calm])) < 1e-9, k
    assert np.array_equal(a.metrics["rise_time_s"][calm], b.metrics["rise_time_s"][calm])
    for k in ("contact_loss", "force_limit", "saturated"):
        assert np.array_equal(a.flags[k][calm], b.flags[k][calm]), k
    assert np.array_equal(a.faults[calm], b.faults[calm])
    assert np.array_equal(a.flags["diverged"], b.flags["diverged"])


@pytest.mark.parametrize("example", ["paper-hc-p5", "hc-p5-time-varying", "paper-kb-p5"])
def test_c_engine_lanes_are_the_shipped_controller(example, tmp_path):
    """Each lane of the engine equals the closed loop of the generated controller compiled as
    it ships (ctypes), the tissue and robot of that lane (metrics to 1e-12 N)."""
    from hcsynth.backends.build import CompiledController, build_shared
    from hcsynth.physics.laws import Contact
    from hcsynth.robust.engine import run_lanes_c

    d = hcsynth.design(hcsynth.load_spec(EXAMPLES / f"{example}.yaml"))
    model = hcsynth.lower(d)
    shipped = CompiledController(build_shared(model, "c", str(tmp_path)), model)
    n = 3
    lanes = Lanes(model="hunt_crossley", params=table2_tissues(n, seed=9), final=np.array([5.0, 3.0, 8.0]),
                  gain=np.array([1.0, 0.8, 1.2]), delay=np.array([0, 1, 0]))
    res = run_lanes_c(d, lanes, 6000)
    ref = d.spec.simulation.reference
    for i in range(n):
        r = type(ref)(initial=ref.initial, final=float(lanes.final[i]), step_time=ref.step_time)
        tr = hcsynth.simulate(d, tissue=Contact("hunt_crossley", {k: float(v[i]) for k, v in lanes.params.items()}),
                              reference=r, robot_gain=float(lanes.gain[i]), delay_samples=int(lanes.delay[i]),
                              controller=shipped)
        m = hcsynth.metrics(tr, r)
        assert res.metrics["mfe_n"][i] == pytest.approx(m["mfe_n"], rel=1e-12, abs=1e-12)
        assert res.metrics["peak_n"][i] == pytest.approx(m["peak_n"], rel=1e-12)
        assert int(res.faults[i]) == tr.faults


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


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_dask_cluster_gives_the_same_result_even_when_a_worker_is_killed():
    """A real LocalCluster on loopback: 2 workers, one killed (SIGKILL) mid-run; Dask retries its
    chunks and the per-sample result is identical to the in-process run."""
    from dask.distributed import Client, LocalCluster

    spec = hcsynth.load_spec(ROBUST)
    local = robustness(spec, samples=96, engine="c")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        box = {}
        t = threading.Thread(target=lambda: box.update(res=robustness(spec, samples=96, engine="c",
                                                                        scheduler=cluster.scheduler_address)))
        t.start()
        time.sleep(1.5)
        os.kill(pids[0], signal.SIGKILL)
        t.join(timeout=120)
        assert not t.is_alive()
    remote = box["res"]
    for k, v in local.per_sample.items():
        assert np.array_equal(v, remote.per_sample[k], equal_nan=v.dtype.kind == "f"), k
    assert remote.summary["workers"] >= 1


def test_an_unreachable_scheduler_exits_2_within_10_seconds():
    t0 = time.monotonic()
    code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", f"tcp://127.0.0.1:{_free_port()}")
    assert time.monotonic() - t0 < 10
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--scheduler" in err, err


def test_the_command_with_workers_json_csv_plot_requirements_and_the_worst_case(tmp_path):
    csv, png, worst = tmp_path / "r.csv", tmp_path / "r.png", tmp_path / "worst.yaml"
    code, out, err = run_cli("robustness", ROBUST, "--samples", "60", "--workers", "2", "--json", "--csv", csv,
                             "--plot", png, "--emit-worst", worst, "--require", "p_unstable<=1",
                             "--require", "mfe_n.p95<100")
    assert code == 0, err
    s = json.loads(out)
    assert s["samples"] == 60 and s["workers"] == 2 and s["engine"] == "c" and s["hcsynth_version"]
    for k in ("p_unstable", "p_contact_loss", "p_force_limit", "p_saturated", "p_overshoot"):
        assert 0 <= s[k] <= 1
    assert set(s["metrics"]) >= {"rise_time_s", "overshoot_n", "mfe_n", "std_n", "gain_margin_db",
                                 "gain_margin_low_db", "phase_margin_deg", "delay_margin_samples"}
    assert all(r["holds"] for r in s["requirements"])
    rows = csv.read_text().splitlines()
    assert len(rows) == 61 and rows[0].startswith("index,")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50000
    # the worst sample, as a plain spec, is reproduced by hcsynth simulate
    w = hcsynth.load_spec(worst)
    assert w.uncertainty is None
    tr = hcsynth.simulate(hcsynth.design(w))
    m = hcsynth.metrics(tr, w.simulation.reference)
    assert m["mfe_n"] == pytest.approx(s["worst"]["metrics"]["mfe_n"], rel=1e-9)
    # a failing requirement exits 1 and names it; a bad one exits 2
    code, out, err = run_cli("robustness", ROBUST, "--samples", "20", "--require", "p_unstable<=0")
    assert code == 1 and "p_unstable<=0" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli("robustness", ROBUST, "--samples", "4", "--require", "__import__('os')<1")
    assert code == 2 and "--require" in err


def test_noise_and_bias_are_reproduced_by_the_worst_spec(tmp_path):
    p = robust_spec(tmp_path, sensor={"noise_std": {"dist": "uniform", "low": 0.0, "high": 0.05},
                                      "bias": {"dist": "normal", "mean": 0.0, "std": 0.02}})
    worst = tmp_path / "w.yaml"
    code, out, err = run_cli("robustness", p, "--samples", "16", "--engine", "numpy", "--json", "--emit-worst", worst)
    assert code == 0, err
    s = json.loads(out)
    w = hcsynth.load_spec(worst)
    assert w.simulation.noise_std > 0 and w.simulation.sensor_bias != 0
    m = hcsynth.metrics(hcsynth.simulate(hcsynth.design(w)), w.simulation.reference)
    assert m["mfe_n"] == pytest.approx(s["worst"]["metrics"]["mfe_n"], rel=1e-12)


def test_a_population_file_is_sampled(tmp_path):
    pop = [{"model": "hunt_crossley", "K": 1500.0, "lambda": 40000.0, "beta": 1.2},
           {"contact": {"model": "kelvin_boltzmann", "K": 636.05, "eta": 156.92, "gamma": 0.052}, "source": "x.csv"}]
    (tmp_path / "pop.yaml").write_text(yaml.safe_dump(pop))
    p = robust_spec(tmp_path, tissue={"population": "pop.yaml"}, robot={"delay_samples": 0, "gain": 1.0},
                    reference={"final": 5.0})
    spec = hcsynth.load_spec(p)
    res = robustness(spec, samples=20, engine="c")
    per = res.per_sample
    assert set(per["tissue_model"]) == {"hunt_crossley", "kelvin_boltzmann"}
    d = hcsynth.design(spec)
    for c in spec.uncertainty.population:  # each sample is the closed loop on its drawn tissue
        m = hcsynth.metrics(hcsynth.simulate(d, tissue=c), spec.simulation.reference)
        sel = per["tissue_model"] == c.model
        assert np.allclose(per["mfe_n"][sel], m["mfe_n"], rtol=1e-9)
        assert np.allclose(per["tissue.K"][sel], c.params["K"])


def _run_with(tmp_path, **unc):
    return robustness(hcsynth.load_spec(robust_spec(tmp_path, **unc)), engine="c")


def test_the_readme_findings_hold(tmp_path):
    """README, "Robustness": no delay, nothing unstable; one sample, unstable only above 10 N;
    two samples, unstable only above 5 N and all of it above 15 N."""
    full = robustness(hcsynth.load_spec(ROBUST), engine="c")
    per = full.per_sample
    assert full.summary["samples"] == 1000 and abs(full.summary["p_unstable"] - 0.585) < 1e-9
    d, f, u = per["delay_samples"], per["final_n"], per["unstable"]
    assert not u[d == 0].any()
    assert u[d == 1].any() and not u[(d == 1) & (f < 10)].any()
    assert not u[(d == 2) & (f < 5)].any() and u[(d == 2) & (f >= 15)].all()
    assert 0.81 <= min(u[d == k].mean() for k in (3, 4, 5)) and max(u[d == k].mean() for k in (3, 4, 5)) <= 0.92
    assert full.summary["metrics"]["mfe_n"]["max"] < 0.9
    pm = full.summary["metrics"]["phase_margin_deg"]
    stable0 = (d == 0) & ~u
    assert 26 <= np.min(per["phase_margin_deg"][stable0]) and np.max(per["phase_margin_deg"][stable0]) <= 72
    assert abs(u[(d == 1) & (f >= 15)].mean() - 0.63) < 0.01 and abs(u[d == 1].mean() - 0.22) < 0.01
    g = per["robot_gain"]
    assert abs(u[(d == 1) & (g < 0.9)].mean() - 0.13) < 0.01 and abs(u[(d == 1) & (g >= 1.1)].mean() - 0.28) < 0.01
    assert pm["max"] <= 72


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
        spec = hcsynth.load_spec(p)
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


def _listener(mode: str):
    """A loopback TCP listener that accepts and then never answers ("silent") or answers with
    garbage; (port, stop)."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop = threading.Event()
    conns = []

    def serve():
        deadline = time.monotonic() + 60
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            conns.append(c)
            if mode == "garbage":
                c.sendall(bytes(range(256)) * 16)
        for c in conns:
            c.close()
        srv.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv.getsockname()[1], stop.set


@pytest.mark.parametrize("mode", ["silent", "garbage"])
def test_a_scheduler_that_never_answers_or_answers_garbage_ends_in_one_line(mode):
    """Issue 28: a listener that accepts but never answers hung for good; one answering garbage
    ended in an ArrayMemoryError traceback of '3.07 EiB'."""
    from hcsynth.robust.cluster import ANSWER_TIMEOUT_S

    port, stop = _listener(mode)
    try:
        t0 = time.monotonic()
        code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", f"tcp://127.0.0.1:{port}")
        assert time.monotonic() - t0 < ANSWER_TIMEOUT_S + 8
        assert code == 2 and len(err.strip().splitlines()) == 1 and "--scheduler" in err, err
    finally:
        stop()


@pytest.mark.parametrize("address", ["tls://127.0.0.1:8786", "ucx://127.0.0.1:8786", "inproc://x", "127.0.0.1:8786"])
def test_a_transport_other_than_tcp_is_refused_in_one_line(address):
    code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", address)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "tcp://" in err, err


def test_a_scheduler_without_workers_ends_in_one_line():
    from dask.distributed import LocalCluster

    from hcsynth.robust.cluster import WORKERS_TIMEOUT_S

    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        t0 = time.monotonic()
        code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", cluster.scheduler_address)
        assert time.monotonic() - t0 < WORKERS_TIMEOUT_S + 10
    assert code == 2 and len(err.strip().splitlines()) == 1 and "no worker" in err, err


def test_noisy_lanes_run_in_memory_bounded_groups_with_the_same_numbers(monkeypatch):
    """Issue 28: with sensor noise the engine held every step's noise of a whole chunk (3.96 GB for
    120 s x 8192 samples); lanes now run in groups whose noise fits NOISE_BYTES_MAX, lane for
    lane the same numbers."""
    from hcsynth.robust import engine

    data = yaml.safe_load(ROBUST.read_text())
    data["uncertainty"]["sensor"] = {"noise_std": {"dist": "uniform", "low": 0.001, "high": 0.01}}
    data["uncertainty"]["robot"]["delay_samples"] = 0
    spec = hcsynth.spec_from_dict(data, source=str(ROBUST))
    whole = run_chunk(spec, 0, 48, engine="c")
    steps = int(round(spec.simulation.duration / spec.sample_time))
    monkeypatch.setattr(engine, "NOISE_BYTES_MAX", 8 * steps * 16)  # groups of 16 lanes
    calls = []
    real = engine._run_lanes_c
    monkeypatch.setattr(engine, "_run_lanes_c", lambda *a, **k: calls.append(a[1].size) or real(*a, **k))
    grouped = run_chunk(spec, 0, 48, engine="c")
    assert max(calls) == 16 and sum(calls) == 48
    for k, v in whole.items():
        if v.dtype.kind in "fbi":
            assert np.array_equal(v, grouped[k], equal_nan=v.dtype.kind == "f"), k


def test_a_run_whose_only_worker_leaves_ends_in_one_line(monkeypatch):
    """Issue 28: the only worker stopped mid-run ended in a traceback or a wait for good; now in one
    line: Dask's cancellation of the chunks (their input died with the worker), or, when no chunk
    finishes for STALL_TIMEOUT_S (here 4 s), a SpecError naming the workers left."""
    import subprocess
    import sys

    from dask.distributed import LocalCluster

    from hcsynth.robust import cluster as cl

    monkeypatch.setattr(cl, "STALL_TIMEOUT_S", 4)
    spec = hcsynth.load_spec(ROBUST)
    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        # one worker without a nanny (nothing restarts it), on loopback
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address,
                                   "--no-nanny", "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            box = {}

            def run():
                try:
                    robustness(spec, samples=8000, engine="numpy", scheduler=cluster.scheduler_address)
                except hcsynth.SpecError as e:
                    box["error"] = str(e)

            t = threading.Thread(target=run)
            t.start()
            deadline = time.monotonic() + 30
            while not cluster.scheduler.workers and time.monotonic() < deadline:
                time.sleep(0.2)
            time.sleep(2.0)
            worker.kill()  # the only worker stops mid-run
            t.join(timeout=60)
            assert not t.is_alive()
        finally:
            worker.kill()
            worker.wait(timeout=10)
    err = box.get("error", "")  # Dask cancels the chunks whose input died with the worker, or none finishes
    assert ("cancelled" in err or "no chunk finished in 4 s (0 workers left)" in err) and "\n" not in err, box


def test_the_engine_signature_table_is_the_kernels_prototype():
    """Issue 22 item 4: one signature table for the engine's ctypes call (argtypes set from it),
    equal, name for name and type for type, to the C prototype the kernel template prints."""
    import ctypes
    import re

    from hcsynth.robust import engine

    d = hcsynth.design(hcsynth.load_spec(ROBUST))
    src = engine.kernel_source(hcsynth.lower(d, "double"), "hunt_crossley")
    proto = re.search(r"int \w+_engine\((.*?)\)\s*\{", src, re.S).group(1)
    c_types = {"long": ctypes.c_long, "double": ctypes.c_double, "int": ctypes.c_int,
               "double *": ctypes.POINTER(ctypes.c_double), "long *": ctypes.POINTER(ctypes.c_long)}
    params = []
    for p in proto.split(","):
        p = " ".join(p.replace("const ", "").split())
        name = p.split()[-1].lstrip("*")
        kind = p[: p.rindex(name)].strip().replace(" *", " *")
        params.append((name, c_types[kind if not kind.endswith("*") else kind[:-1].strip() + " *"]))
    assert [n for n, _ in params] == [n for n, _ in engine.ENGINE_SIGNATURE]
    assert [t for _, t in params] == [t for _, t in engine.ENGINE_SIGNATURE]
