"""hcsynth certify (issue 23): sound on every box tested against dense eigenvalue sampling,
boundaries within 2 % of a box's edge included; the polynomial it proves on is the closed
loop's own; the goals' boxes decided; the command line's verdicts, exit codes and files."""

from __future__ import annotations

import json
import math
import numpy as np
import pytest
import types
import yaml
from fractions import Fraction

from hcsynth import design, load_spec
from hcsynth.analysis.certify import _padd, box_of, certify, exclusion, loop_polynomials
from hcsynth.analysis.true_loop import Samples, linear_analysis
from hcsynth.control.margins import Loops
from hcsynth.control.plant import discrete_plants
from hcsynth.numerics import Interval
from hcsynth.physics.laws import LAWS, Contact
from hcsynth.physics.linearize import linearize

from conftest import ROOT, run_cli


ROBUST = ROOT / "examples" / "robust-hc-p5.yaml"


PAPER = {"hunt_crossley": {"K": 2000.0, "lambda": 40000.0, "beta": 1.23}, "kelvin_voigt": {"K": 629.11, "b": 112.72},
         "elastic": {"K": 628.92}}


def _spec(law="hunt_crossley", tissue=None, gain=(1.0, 1.0), delays=(0,), force=(5.0, 5.0), base=ROBUST, poles=None):
    """The robust example's design on ``law`` over a box: tissue ranges {param: (low, high)}."""
    spec = load_spec(base)
    p = PAPER[law]
    t = {"model": law, **{k: {"dist": "uniform", "low": lo, "high": hi} for k, (lo, hi) in (tissue or {}).items()}}
    unc = {"tissue": t, "robot": {"gain": {"dist": "uniform", "low": gain[0], "high": gain[1]},
                                  "delay_samples": {"dist": "choice", "values": list(delays)}},
           "reference": {"final": {"dist": "uniform", "low": force[0], "high": force[1]}}, "samples": 100}
    sim = spec.as_mapping()["simulation"]
    sim["tissue"] = {"model": law, **p}
    changes = {"contact": {"model": law, **p}, "simulation": sim, "uncertainty": unc}
    if poles:
        changes["poles"] = poles
    return spec.replace(**changes)


def _dense(d, n=2000, seed=0):
    """Eigenvalue verdicts at n points of the box (uniform, 64 of them corners)."""
    rng = np.random.default_rng(seed)
    ranges, tissues = box_of(d.spec)
    by = {r.name: r for r in ranges}
    law = tissues[0]

    def draw(r):
        if r.values:
            return rng.choice(np.array(r.values), n)
        u = rng.random(n)
        u[:64] = rng.integers(0, 2, 64)
        return r.lo + (r.hi - r.lo) * u

    s = Samples(index=np.arange(n), tissue_model=np.full(n, law),
                tissue={k: draw(by[f"tissue.{k}"]) for k in LAWS[law].parameters},
                damping_exponent=np.full(n, "beta"), gain=draw(by["robot_gain"]),
                velocity_damping=draw(by["velocity_damping"]), delay_samples=draw(by["delay_samples"]).astype(np.int64),
                noise_std=np.zeros(n), bias=np.zeros(n), final=draw(by["force_n"]))
    return linear_analysis(d, s)


def _dense_point(d, ce) -> float:
    t = ce["tissue"]
    s = Samples(index=np.zeros(1, dtype=np.int64), tissue_model=np.array([t["model"]]),
                tissue={k: np.array([v]) for k, v in t.items() if k != "model"}, damping_exponent=np.array(["beta"]),
                gain=np.array([ce["robot_gain"]]), velocity_damping=np.array([ce["velocity_damping"]]),
                delay_samples=np.array([ce["delay_samples"]]), noise_std=np.zeros(1), bias=np.zeros(1),
                final=np.array([ce["force_n"]]))
    return float(linear_analysis(d, s)["spectral_radius"][0])


def _edge(d, F_lo, F_hi, delay=1, gain=1.0) -> float:
    """The force at which the nominal tissue's loop loses stability (bisection on eigenvalues)."""
    spec = d.spec

    def unstable(F):
        ce = {"tissue": {"model": spec.contact.model, **spec.contact.params}, "robot_gain": gain,
              "velocity_damping": spec.velocity_damping, "delay_samples": delay, "force_n": F}
        return _dense_point(d, ce) >= 1.0

    assert not unstable(F_lo) and unstable(F_hi)
    for _ in range(50):
        mid = 0.5 * (F_lo + F_hi)
        F_lo, F_hi = (F_lo, mid) if unstable(mid) else (mid, F_hi)
    return F_hi


def _cli(*args):
    """The command line in a process of its own (forked from the tests' CLI server)."""
    code, out, err = run_cli(*args, timeout=300)
    return types.SimpleNamespace(returncode=code, stdout=out, stderr=err)


def test_the_polynomial_is_the_closed_loops_own():
    """The roots of Q = P0 + a P_lambda + b P_K (z = 1 + delta) are the eigenvalues of the closed
    loop the margins analyse, on every algebraic law, several axes and delays."""
    d = design(load_spec(ROBUST))
    rng = np.random.default_rng(3)
    ref = d.loop()
    for law in PAPER:
        for _ in range(6):
            p = {k: v * rng.uniform(0.6, 1.4) if k != "beta" else rng.uniform(1.05, 1.5) for k, v in PAPER[law].items()}
            F, g, kv, dl = rng.uniform(1, 20), rng.uniform(0.5, 1.5), float(rng.choice([0.0, 0.05, 3.0])), int(rng.integers(0, 4))
            lin = linearize(Contact(law, p), F)
            P0, Pl, PK = loop_polynomials(d, kv, dl)
            Q = _padd(_padd(P0, [Fraction(g * lin.lambda_tilde) * c for c in Pl]), [Fraction(g * lin.K_tilde) * c for c in PK])
            roots = np.roots([float(c) for c in Q[::-1]]) + 1.0
            Phi, Gamma, D = discrete_plants({"K_tilde": np.array([lin.K_tilde]), "lambda_tilde": np.array([lin.lambda_tilde]),
                                             "lag": np.array([0.0])}, np.array([kv]), d.sample_time, delta=True)
            C = np.zeros(Phi.shape[1])
            C[0] = 1.0
            loops = Loops(M=ref.M, K=ref.K, La=ref.La, Phi=Phi, Gamma=Gamma, C=C, ts=d.sample_time, gain=np.array([g]),
                          delay=np.array([dl]), D=D, M_minus_I=ref.M_minus_I)
            ev = np.linalg.eigvals(loops.closed_loop(np.array([0]), np.array([1.0]))[0])
            assert len(roots) == len(ev)
            assert np.max(np.abs(roots)) == pytest.approx(np.max(np.abs(ev)), abs=1e-9)


def test_interval_arithmetic_encloses_every_point():
    rng = np.random.default_rng(5)
    for _ in range(200):
        lo, hi = sorted(rng.uniform(0.1, 5.0, 2))
        e0, e1 = sorted(rng.uniform(0.5, 3.0, 2))
        x, y = Interval(lo, hi), Interval(e0, e1)
        for f_iv, f in ((lambda a, b: a * b - a / b, lambda a, b: a * b - a / b), (lambda a, b: a ** b, lambda a, b: a ** b),
                        (lambda a, b: ((a.log() / b).exp()), lambda a, b: math.exp(math.log(a) / b))):
            box = f_iv(x, y)
            for a in (lo, hi, 0.5 * (lo + hi)):
                for b in (e0, e1):
                    assert box.lo <= f(a, b) <= box.hi
    law = LAWS["hunt_crossley"]
    p = {"K": Interval(1500.0, 2500.0), "lambda": Interval(3e4, 5e4), "beta": Interval(1.1, 1.4)}
    k_t, l_t = law.enclosure(p, Interval(2.0, 20.0), "beta")
    for K in (1500.0, 2500.0):
        for beta in (1.1, 1.4):
            for F in (2.0, 20.0):
                lin = linearize(Contact("hunt_crossley", {"K": K, "lambda": 3e4, "beta": beta}), F)
                assert k_t.contains(lin.K_tilde) and l_t.contains(lin.lambda_tilde)


def test_an_unstable_rectangle_is_never_proved():
    """A polygon of (a, b) with an unstable member (the loop gain beyond its margin) is not proved;
    one just inside the margin is."""
    d = design(load_spec(ROBUST))
    lin = d.linearization
    P0, Pl, PK = loop_polynomials(d, 0.05, 0)
    k_high = d.margins.gain_interval[1]
    from hcsynth.analysis.certify import _corners

    for top, want in ((0.95, True), (1.05, False)):
        g = Interval(1.0, k_high * top)
        assert exclusion(_corners(P0, Pl, PK, Interval(lin.lambda_tilde), Interval(lin.K_tilde), g))[0] is want


@pytest.mark.parametrize("seed", range(3))
def test_sound_on_random_boxes_against_dense_eigenvalue_sampling(seed):
    rng = np.random.default_rng(100 + seed)
    verdicts = []
    for _ in range(5):
        law = str(rng.choice(list(PAPER)))
        tissue = {}
        for k, v in PAPER[law].items():
            w = rng.uniform(0.02, 0.3)
            tissue[k] = (v - 0.1 * w, v + 0.1 * w) if k == "beta" else (v * (1 - w), v * (1 + w))
        g0 = rng.uniform(0.3, 1.5)
        F0 = rng.uniform(1, 10)
        spec = _spec(law, tissue, (g0, g0 + rng.uniform(0, 0.8)), sorted(set(rng.integers(0, 3, 2).tolist())),
                     (F0, F0 + rng.uniform(0, 15)))
        d = design(spec)
        c = certify(d, resolution=16, bounds=False)
        dense = _dense(d, 600, seed)
        if c.verdict == "proved":
            assert dense["linear_stable"].all(), "proved, but a point of the box is unstable"
        if c.verdict == "refuted":
            ce = c.counterexample
            one = _dense_point(d, ce)
            assert one > 1.0 and one == pytest.approx(ce["spectral_radius"], rel=1e-9)
        verdicts.append(c.verdict)
    assert "proved" in verdicts or "refuted" in verdicts


@pytest.mark.parametrize("distance", [0.02, 0.005])
def test_a_boundary_within_2_percent_of_the_box_edge(distance):
    """The paper's tissue with one sample of delay loses stability at F* near 18.6 N: the box
    2-F*(1 - distance) is proved (and dense sampling agrees), 2-F*(1 + distance) refuted with a
    counterexample above F*."""
    d0 = design(_spec(delays=(1,), force=(2.0, 5.0)))
    F_star = _edge(d0, 2.0, 25.0)
    inside = design(_spec(delays=(1,), force=(2.0, F_star * (1 - distance))))
    c = certify(inside, bounds=False)
    assert c.verdict == "proved", c.method
    assert _dense(inside, 800)["linear_stable"].all()
    outside = certify(design(_spec(delays=(1,), force=(2.0, F_star * (1 + distance)))))
    assert outside.verdict == "refuted" and outside.counterexample["force_n"] > F_star


def test_the_goal_boxes_are_decided_within_30_seconds_each():
    """The paper's HC p = 5 design over Table 2 at +-3 sigma, robot gain 0.7-1.3, 2-20 N:
    proved without delay, refuted with 0-1 sample (the counterexample has the sample); the
    paper's tissue with one sample at 2-18.4 N: proved; a Kelvin-Voigt design (p = 20, lower gain
    limit 0.035) with a robot gain down to 0.02: refuted below its lower gain margin."""
    base = yaml.safe_load(ROBUST.read_text())

    def robust(delays, final=(2.0, 20.0)):
        u = dict(base["uncertainty"])
        u["robot"] = {"gain": {"dist": "uniform", "low": 0.7, "high": 1.3}, "delay_samples": {"dist": "choice", "values": delays}}
        u["reference"] = {"final": {"dist": "uniform", "low": final[0], "high": final[1]}}
        return load_spec(ROBUST).replace(uncertainty=u)

    c = certify(design(robust([0])), bounds=False)
    assert c.verdict == "proved" and c.elapsed_s < 30
    c = certify(design(robust([0, 1])))
    assert c.verdict == "refuted" and c.counterexample["delay_samples"] == 1 and c.elapsed_s < 30
    c = certify(design(_spec(delays=(1,), force=(2.0, 18.4))), bounds=False)
    assert c.verdict == "proved" and c.elapsed_s < 30
    kv = design(_spec("kelvin_voigt", gain=(0.02, 1.0), force=(5.0, 5.0), poles=[-20.0, -20.0]))
    k_low = kv.margins.gain_interval[0]
    assert k_low > 0.02
    c = certify(kv)
    assert c.verdict == "refuted" and c.counterexample["robot_gain"] < k_low and c.elapsed_s < 30
    # the p = 5 design's own lower limit is below 0.02: the same gain range is proved
    kv5 = design(_spec("kelvin_voigt", gain=(0.02, 1.0), force=(5.0, 5.0)))
    assert kv5.margins.gain_interval[0] < 0.02 and certify(kv5, bounds=False).verdict == "proved"


def test_the_worst_margin_bounds_hold_against_dense_sampling():
    d = design(_spec(tissue={"K": (1800.0, 2200.0)}, gain=(0.8, 1.2), force=(3.0, 12.0)))
    c = certify(d)
    assert c.verdict == "proved"
    dense = _dense(d, 1500)
    for key in ("gain_margin_db", "gain_margin_low_db", "disk_alpha", "delay_margin_samples"):
        w = c.worst[key]
        true_min = float(np.nanmin(dense[key]))  # the dense points' worst: an upper bound of the box's worst
        assert w["lower"] is not None and 0.0 < w["lower"] <= true_min, (key, w, true_min)
        assert w["lower"] <= w["upper"]
    assert c.worst["delay_margin_int_samples"]["lower"] is not None


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_the_proved_margin_bounds_are_tight_on_a_single_point(delay):
    """A box that is one loop: every proved lower bound is below that loop's own margin (the
    design's margin computation, tested against python-control and closed forms elsewhere)
    and close to it: gain, lower gain and disk margins within 0.5 %, the delay margin within
    3 % (its arc is checked at points), the integer delay margin the fractional one's floor."""
    d = design(_spec(delays=(delay,), force=(5.0, 5.0)))
    c = certify(d)
    assert c.verdict == "proved"
    point = _dense(d, 64)  # the box's one loop, 64 times
    for key, tight in (("gain_margin_db", 0.005), ("gain_margin_low_db", 0.005), ("disk_alpha", 0.005),
                       ("delay_margin_samples", 0.03)):
        own = float(point[key][0])
        assert c.worst[key]["upper"] == pytest.approx(own, rel=1e-9)
        assert own * (1 - tight) <= c.worst[key]["lower"] <= own, key
    assert c.worst["delay_margin_int_samples"]["lower"] == math.floor(float(point["delay_margin_samples"][0]))


LAG = {"kelvin_boltzmann": ROOT / "examples" / "paper-kb-p5.yaml", "qlv": ROOT / "examples" / "qlv-p5.yaml"}


def _lag_spec(law, widths, gain=(0.7, 1.3), delays=(0,), force=(5.0, 5.0), kv=None):
    """A lag law's shipped design over a box: each parameter +-widths[k] (relative; beta
    absolute), and optionally a range of velocity damping."""
    spec = load_spec(LAG[law])
    t = {"model": law}
    for k, v in spec.contact.params.items():
        w = widths.get(k, 0.0)
        t[k] = {"dist": "uniform", "low": v - w, "high": v + w} if k == "beta" else \
            {"dist": "uniform", "low": v * (1 - w), "high": v * (1 + w)} if w else v
    robot = {"gain": {"dist": "uniform", "low": gain[0], "high": gain[1]},
             "delay_samples": {"dist": "choice", "values": list(delays)}}
    if kv:
        robot["velocity_damping"] = {"dist": "uniform", "low": kv[0], "high": kv[1]}
    return spec.replace(uncertainty={"tissue": t, "robot": robot, "samples": 100,
                                     "reference": {"final": {"dist": "uniform", "low": force[0], "high": force[1]}}})


def test_a_lag_law_is_proved_over_its_box_and_refuted_at_the_delay_that_breaks_it():
    """The paper's Kelvin-Boltzmann design over +-20 % tissue (K, eta and the lag gamma), robot
    gain 0.7-1.3: delays 0-2 proved within 30 s, every proved bound below every one of 2000
    dense points' margins; delays 0-4 refuted at 4 samples, the counterexample's own loop
    unstable. The README's figures ("Certification"): a gain margin of at least 1.3 dB (1.5 dB
    at the worst point), the counterexample on the corner K, eta +20 %, gamma -20 %, gain 1.3."""
    w = {"K": 0.2, "eta": 0.2, "gamma": 0.2}
    d = design(_lag_spec("kelvin_boltzmann", w, delays=(0, 1, 2)))
    c = certify(d)
    assert c.verdict == "proved" and c.elapsed_s - c.bounds_s < 30, c.method  # decided within 30 s
    assert all("lag rate" in m["theorem"] for m in c.method)
    dense = _dense(d, 2000)
    assert dense["linear_stable"].all()
    for key in ("gain_margin_db", "gain_margin_low_db", "disk_alpha", "delay_margin_samples"):
        assert 0.0 < c.worst[key]["lower"] <= np.nanmin(dense[key]), key  # proved below every point's margin
    gm = c.worst["gain_margin_db"]
    assert round(gm["lower"], 1) >= 1.3 and round(gm["upper"], 1) == 1.5
    extra = c.worst["delay_margin_int_samples"]["lower"]  # delays 0-2 plus that many proved: none unstable
    more = _dense(design(_lag_spec("kelvin_boltzmann", w, delays=tuple(range(extra, 3 + extra)))), 1000)
    assert extra >= 1 and more["linear_stable"].all()
    bad = certify(design(_lag_spec("kelvin_boltzmann", w, delays=(0, 1, 2, 3, 4))))
    ce = bad.counterexample
    assert bad.verdict == "refuted" and ce["delay_samples"] == 4 and bad.elapsed_s < 30
    radius = _dense_point(d, ce)
    assert radius > 1.0 and radius == pytest.approx(ce["spectral_radius"], rel=1e-9)
    p = load_spec(LAG["kelvin_boltzmann"]).contact.params
    assert ce["robot_gain"] == 1.3 and ce["tissue"]["K"] == pytest.approx(1.2 * p["K"])
    assert ce["tissue"]["eta"] == pytest.approx(1.2 * p["eta"]) and ce["tissue"]["gamma"] == pytest.approx(0.8 * p["gamma"])


def test_the_lag_polynomial_is_the_closed_loops_own():
    """On both lag laws, with delays and axes, the roots of Q = P0 + a P_lambda + b P_K at the
    lag's rate are the eigenvalues of the closed loop the margins analyse."""
    from hcsynth.physics.linearize import linearize_batch

    rng = np.random.default_rng(8)
    for law, path in LAG.items():
        d = design(load_spec(path))
        for _ in range(4):
            p = {k: v * rng.uniform(0.7, 1.3) if k != "beta" else v + rng.uniform(-0.1, 0.1)
                 for k, v in d.spec.contact.params.items()}
            F, g, kv, dl = rng.uniform(1, 15), rng.uniform(0.5, 1.5), float(rng.choice([0.0, 0.05, 3.0])), int(rng.integers(0, 3))
            lin = linearize_batch(law, {k: np.array([v]) for k, v in p.items()}, np.array([F]))
            P0, Pl, PK = loop_polynomials(d, kv, dl, rate=1.0 / p["gamma"])
            a, b = g * float(lin["lambda_tilde"][0]), g * float(lin["K_tilde"][0])
            Q = _padd(_padd(P0, [Fraction(a) * c for c in Pl]), [Fraction(b) * c for c in PK])
            roots = np.roots([float(c) for c in Q[::-1]]) + 1.0
            ce = {"tissue": {"model": law, **p}, "robot_gain": g, "velocity_damping": kv, "delay_samples": dl, "force_n": F}
            assert np.max(np.abs(roots)) == pytest.approx(_dense_point(d, ce), abs=1e-9)


def test_the_plant_structure_bounds_hold_against_finite_differences():
    """The ball-arithmetic bounds on how the plant polynomials move with the lag rate and the
    velocity damping exceed central differences at points across the box, and are within 10 %
    of the largest difference seen (the adjugate's numerator is not a difference of two
    characteristic polynomials, which interval arithmetic would widen)."""
    from hcsynth.analysis.certify import plant_derivative_bounds, plant_polynomials

    ts = 1e-3
    for kv, rate, w in ((0.05, 19.23, 0.2), (3.0, 2.0, 0.05), (20.0, 19.0, 0.3), (0.05, None, 0.5)):
        for direction in ("rate", "velocity_damping"):
            if rate is None and direction == "rate":
                continue
            kv_iv = Interval(kv * (1 - w), kv * (1 + w)) if direction == "velocity_damping" else Interval(kv)
            rate_iv = None if rate is None else Interval(rate * (1 - w), rate * (1 + w)) if direction == "rate" else Interval(rate)
            bound = plant_derivative_bounds(kv_iv, rate_iv, ts)[direction]
            seen = [np.zeros(len(x)) for x in bound]
            for t in np.linspace(0.0, 1.0, 9):
                iv = rate_iv if direction == "rate" else kv_iv
                x = iv.lo + (iv.hi - iv.lo) * t
                h = 1e-5 * x
                args = [(kv, ts, x + s * h) if direction == "rate" else (x + s * h, ts, rate) for s in (-1, 1)]
                lo_p, hi_p = (plant_polynomials(*a) for a in args)
                for i in range(3):
                    fd = np.abs(np.array([float(c) for c in hi_p[i]]) - np.array([float(c) for c in lo_p[i]])) / (2 * h)
                    seen[i] = np.maximum(seen[i], fd[:len(seen[i])])
            for i in range(3):
                assert np.all(seen[i] <= bound[i] * (1 + 1e-3) + 1e-30), (kv, rate, direction, i)
                tight = seen[i] > 1e-9 * np.max(seen[i])  # not a coefficient that is 0 at every point
                assert np.all(bound[i][tight] <= 1.1 * seen[i][tight]), (kv, rate, direction, i)


@pytest.mark.parametrize("seed", range(2))
def test_sound_on_random_lag_law_and_velocity_damping_boxes(seed):
    """Kelvin-Boltzmann, qlv and Hunt-Crossley boxes, half of them with a range of velocity
    damping (a side of the box now): a proof is never contradicted by 1000 dense eigenvalue
    points, a counterexample's loop is unstable on an independent eigenvalue computation."""
    rng = np.random.default_rng(200 + seed)
    verdicts = []
    for i in range(4):
        law = ("kelvin_boltzmann", "qlv", "hunt_crossley", "kelvin_boltzmann")[i]
        kv0 = rng.uniform(0.0, 5.0)
        kv = (kv0, kv0 + rng.uniform(0.01, 5.0)) if rng.random() < 0.5 else None
        g0, F0 = rng.uniform(0.3, 1.4), rng.uniform(1.0, 10.0)
        gain, force = (g0, g0 + rng.uniform(0.0, 0.8)), (F0, F0 + rng.uniform(0.0, 10.0))
        delays = sorted(set(rng.integers(0, 4, 2).tolist()))
        if law == "hunt_crossley":
            spec = _spec(law, {k: (v * 0.9, v * 1.1) for k, v in PAPER[law].items() if k != "beta"}, gain, delays, force)
            if kv:
                u = spec.as_mapping()["uncertainty"]
                u["robot"]["velocity_damping"] = {"dist": "uniform", "low": kv[0], "high": kv[1]}
                spec = spec.replace(uncertainty=u)
        else:
            widths = {k: (rng.uniform(0.0, 0.03) if k == "beta" else rng.uniform(0.02, 0.3))
                      for k in load_spec(LAG[law]).contact.params}
            spec = _lag_spec(law, widths, gain, delays, force, kv)
        d = design(spec)
        c = certify(d, resolution=16, bounds=False)
        if c.verdict == "proved":
            assert _dense(d, 1000, seed)["linear_stable"].all(), "proved, but a point of the box is unstable"
        if c.verdict == "refuted":
            one = _dense_point(d, c.counterexample)
            assert one > 1.0 and one == pytest.approx(c.counterexample["spectral_radius"], rel=1e-9)
        verdicts.append(c.verdict)
    assert "proved" in verdicts


def test_the_command_line_verdicts_json_and_counterexample(tmp_path):
    base = yaml.safe_load(ROBUST.read_text())
    base["uncertainty"]["robot"] = {"gain": {"dist": "uniform", "low": 0.7, "high": 1.3},
                                    "delay_samples": {"dist": "choice", "values": [0, 1]}}
    bad = tmp_path / "d01.yaml"
    bad.write_text(yaml.safe_dump(base))
    p = _cli("certify", bad, "--json", "--quiet", "--emit-counterexample", tmp_path / "ce.yaml")
    assert p.returncode == 1, p.stderr
    j = json.loads(p.stdout)
    assert j["verdict"] == "refuted" and j["certify_sigma"] == 3.0
    assert set(j["counterexample"]) == {"tissue", "force_n", "robot_gain", "velocity_damping", "delay_samples",
                                        "spectral_radius"}
    assert j["box"]["tissue.K"]["low"] == pytest.approx(1732.23 - 3 * 275.82)
    assert {"verdict", "box", "counterexample", "worst", "method", "elapsed_s", "hcsynth_version"} <= set(j)
    sim = _cli("simulate", tmp_path / "ce.yaml", "--json")
    assert sim.returncode == 1 and json.loads(sim.stdout)["safety"]["unstable"] is True
    good = _cli("certify", ROOT / "examples" / "paper-hc-p5.yaml")
    assert good.returncode == 2 and good.stderr.count("\n") == 1 and "uncertainty" in good.stderr
    res = _cli("certify", bad, "--resolution", "0")
    assert res.returncode == 2 and "--resolution" in res.stderr
    base["uncertainty"]["robot"]["delay_samples"] = 0
    ok = tmp_path / "d0.yaml"
    ok.write_text(yaml.safe_dump(base))
    p = _cli("certify", ok)
    assert p.returncode == 0 and "PROVED" in p.stdout, p.stdout + p.stderr
    r = _cli("robustness", ok, "--samples", "50", "--quiet", "--require", "certified")
    assert r.returncode == 0 and "require certified" in r.stdout and "measured proved: ok" in r.stdout
    r = _cli("robustness", bad, "--samples", "50", "--quiet", "--require", "certified")
    assert r.returncode == 1 and "certified" in r.stderr


def test_a_scheduled_controller_is_certified_on_its_interpolated_compensator():
    """The schedule's frozen compensator in a grid cell, as exact polynomials in the fraction f:
    its roots are the eigenvalues of the frozen loop robustness analyses (forces off the grid
    nodes, where a placed double pole makes roots hypersensitive); the shipped example is
    proved over 2-20 N with one sample of delay and dense sampling agrees (and with a velocity
    damping of 0-4 as well); robot gains up to 4 are refuted."""
    from hcsynth import lower
    from hcsynth.analysis.certify import FPoly, scheduled_polynomials

    spec = load_spec(ROOT / "examples" / "hc-p5-scheduled.yaml")
    d = design(spec)
    sc = lower(d, "double").program.schedule
    for F in (2.7, 4.1, 7.3, 12.9, 19.4):
        i = max(k for k in range(len(sc.grid) - 1) if sc.grid[k] <= F)
        f = (F - sc.grid[i]) * sc.inv[i]
        P0, Pl, PK = scheduled_polynomials(d, i, spec.velocity_damping, 1)
        lin = linearize(spec.contact, F)
        Q = _padd(_padd(P0, [Fraction(lin.lambda_tilde) * c for c in Pl]), [Fraction(lin.K_tilde) * c for c in PK])
        roots = np.roots([float(FPoly.of(c).at(Fraction(f))) for c in Q[::-1]]) + 1.0
        ce = {"tissue": {"model": "hunt_crossley", **spec.contact.params}, "robot_gain": 1.0,
              "velocity_damping": spec.velocity_damping, "delay_samples": 1, "force_n": F}
        assert np.max(np.abs(roots)) == pytest.approx(_dense_point(d, ce), abs=1e-9)
    c = certify(d, bounds=False)  # the decision's time (the README's test checks the bounds)
    assert c.verdict == "proved" and c.elapsed_s < 30
    assert _dense(d, 400)["linear_stable"].all()
    m = spec.as_mapping()
    m["uncertainty"]["robot"] = {"gain": {"dist": "uniform", "low": 0.5, "high": 4.0}, "delay_samples": 1}
    from hcsynth import spec_from_dict

    bad = certify(design(spec_from_dict(m, "scheduled-gain-4")))
    assert bad.verdict == "refuted" and _dense_point(d, bad.counterexample) > 1.0
    # with a range of velocity damping too: the interpolated compensator and the plant's structure at once
    m["uncertainty"]["robot"] = {"delay_samples": 1, "velocity_damping": {"dist": "uniform", "low": 0.0, "high": 4.0}}
    dk = design(spec_from_dict(m, "scheduled-kv"))
    ck = certify(dk, bounds=False)
    assert ck.verdict == "proved" and "velocity damping" in ck.method[0]["theorem"]
    assert _dense(dk, 600)["linear_stable"].all()


def test_a_delay_aware_schedule_is_proved_over_the_set_points_and_its_corners_are_what_certify_tries():
    """A scheduled design made for 2 samples of delay, on 4 true samples, over set-points of
    2-20 N: the compensator's degree makes a bound of the fraction's term on coefficient
    magnitudes, and the theta intervals' first-order move, too loose (inconclusive within these 200
    boxes before); its first-order Taylor term
    evaluated on the frequency cover proves it in a few boxes, and dense sampling agrees.
    corner_radius is the largest spectral radius of the box's corners and centre."""
    from hcsynth.analysis.certify import corner_radius

    m = load_spec(ROBUST).replace(schedule=[2, 3.5, 5, 8, 12, 20], schedule_on="reference", delay_samples=2,
                                  observer={"Qp": 1e-6}).as_mapping()
    m["uncertainty"]["tissue"] = {"model": "hunt_crossley", "K": 1732.0, "lambda": 41891.0, "beta": 1.23}
    m["uncertainty"]["robot"] = {"gain": 1.0, "delay_samples": 4}
    from hcsynth import spec_from_dict

    d = design(spec_from_dict(m, "scheduled-delay-aware"))
    c = certify(d, bounds=False, box_budget=200)
    assert c.verdict == "proved", c.unproved[:1]
    dense = _dense(d, 400)
    assert dense["linear_stable"].all()
    ranges, _ = box_of(d.spec)
    F = next(r for r in ranges if r.name == "force_n")
    ends = _dense_point(d, {"tissue": {"model": "hunt_crossley", "K": 1732.0, "lambda": 41891.0, "beta": 1.23},
                            "robot_gain": 1.0, "velocity_damping": d.spec.velocity_damping, "delay_samples": 4,
                            "force_n": F.lo})
    assert ends <= corner_radius(d) < 1.0


@pytest.mark.parametrize("sigma", [0.0, -0.5, 0.5])
def test_the_nyquist_plot_draws_the_disk_that_the_gain_interval_describes(sigma):
    """The exclusion region drawn around -1 crosses the real axis at -1/gamma_min and -1/gamma_max
    (a real gain change g turns L into g L: -1 is reached at L = -1/g); |S| peaks at 1/modulus."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hcsynth.cli.plots import _nyquist_disk, _sensitivities
    from hcsynth.control.margins import loop_margins

    d = design(load_spec(ROOT / "examples" / "paper-hc-p5.yaml"))
    mg = loop_margins(d.loop(), sigma=sigma)
    w = np.logspace(-2, math.log10(math.pi / d.sample_time), 4000)
    Lw = d.loop().response(w)
    fig, (a1, a2) = plt.subplots(1, 2)
    _nyquist_disk(a1, Lw, mg)
    xs = a1.patches[0].get_path().vertices[:, 0]
    lo, hi = mg.disk.gain
    assert xs.min() == pytest.approx(-1.0 / lo, rel=1e-4) and xs.max() == pytest.approx(-1.0 / hi, rel=1e-4)
    _sensitivities(a2, w, Lw, mg)
    peak = max(a2.lines[0].get_ydata())
    assert 10 ** (-peak / 20) == pytest.approx(mg.modulus_margin, rel=1e-3)
    plt.close(fig)


def test_on_a_dask_cluster_the_certificate_is_the_same():
    """The cases mapped over a LocalCluster of two workers (127.0.0.1, started and stopped here)
    give the same verdict, counterexample, bounds and counts as in this process: a refuted box,
    a proved one with its bounds (computed here from the workers' proofs), and the scheduled
    example's verdict."""
    from hcsynth.analysis.certify import as_json
    from hcsynth.robust.cluster import certify_mapper

    base = yaml.safe_load(ROBUST.read_text())
    base["uncertainty"]["robot"]["delay_samples"] = {"dist": "choice", "values": [0, 1, 2]}
    base["uncertainty"]["reference"] = {"final": {"dist": "uniform", "low": 2.0, "high": 8.0}}
    base["uncertainty"]["robot"]["gain"] = {"dist": "uniform", "low": 0.9, "high": 1.1}
    from hcsynth import spec_from_dict

    proved = dict(base, uncertainty=dict(base["uncertainty"], robot=dict(base["uncertainty"]["robot"], delay_samples=0)))
    for spec, bounds in ((spec_from_dict(base, "three-delays"), True), (spec_from_dict(proved, "no-delay"), True),
                         (load_spec(ROOT / "examples" / "hc-p5-scheduled.yaml"), False)):
        d = design(spec)
        here = as_json(certify(d, bounds=bounds))
        there = as_json(certify(d, mapper=certify_mapper(2, None, "hcsynth-certify-test"), bounds=bounds))
        for j in (here, there):
            j.pop("elapsed_s"), j.pop("bounds_elapsed_s")
        assert here == there


def test_a_population_is_certified_member_by_member_and_a_lag_member_refutes(tmp_path):
    """Each member its own case: the algebraic members proved, a Kelvin-Boltzmann member refuted at
    a corner of the gain range (eigenvalues), the members listed in the box."""
    (tmp_path / "pop.yaml").write_text(
        "- {model: hunt_crossley, K: 2000.0, lambda: 40000.0, beta: 1.23}\n"
        "- {model: kelvin_voigt, K: 629.11, b: 112.72}\n"
        "- {model: kelvin_boltzmann, K: 636.05, eta: 156.92, gamma: 0.052}\n")
    b = yaml.safe_load(ROBUST.read_text())
    b["uncertainty"]["tissue"] = {"population": "pop.yaml"}
    b["uncertainty"]["robot"] = {"gain": {"dist": "lognormal", "mean": 1.0, "std": 0.1}, "delay_samples": 0}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(b))
    c = certify(design(load_spec(tmp_path / "s.yaml")))
    assert [m["verdict"] for m in c.method] == ["proved", "proved", "refuted"]
    assert c.counterexample["tissue"]["model"] == "kelvin_boltzmann" and len(c.box["tissue"]["members"]) == 3
    mu, sd = math.log(1.0) - 0.5 * math.log1p(0.01), math.sqrt(math.log1p(0.01))
    assert c.box["robot_gain"]["high"] == pytest.approx(math.exp(mu + 3 * sd))
    ce = c.counterexample
    assert ce["robot_gain"] == pytest.approx(math.exp(mu + 3 * sd)) and ce["spectral_radius"] > 1.0


def test_a_counterexample_file_that_cannot_be_written_is_refused_before_the_work(tmp_path):
    for target in (tmp_path, tmp_path / "missing" / "x.yaml"):
        p = _cli("certify", ROBUST, "--emit-counterexample", target, "--quiet")
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--emit-counterexample" in p.stderr + str(target)
        assert p.stdout == ""  # refused before certifying: nothing printed


def test_the_motion_model_is_certified_near_its_design_force_and_refuted_far_from_it():
    """docs/method.md, "Motion rejection": the heartbeat model (examples/hc-p5-heartbeat-model)
    over the Table 2 tissue box, robot gain 0.7-1.3 and 0-5 samples of delay: proved at 4-6 N;
    over 2-20 N refuted, the counterexample's eigenvalues outside the unit circle."""
    from conftest import EXAMPLES

    data = yaml.safe_load((EXAMPLES / "hc-p5-heartbeat-model.yaml").read_text())
    data["uncertainty"] = yaml.safe_load((EXAMPLES / "robust-hc-p5.yaml").read_text())["uncertainty"]
    near = dict(data, uncertainty=dict(data["uncertainty"], reference={"final": {"dist": "uniform", "low": 4.0,
                                                                                 "high": 6.0}}))
    from hcsynth import spec_from_dict

    assert certify(design(spec_from_dict(near)), bounds=False).verdict == "proved"
    far = certify(design(spec_from_dict(data)), bounds=False)
    assert far.verdict == "refuted" and far.counterexample["spectral_radius"] > 1.0
