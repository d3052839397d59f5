"""hcsynth/control/margins.py: every margin against the closed loop's own eigenvalues and
independent frequency sweeps."""

from __future__ import annotations

import control
import math
import numpy as np
import pytest
import scipy.optimize
import scipy.signal
import yaml

from hcsynth import design, parse_spec, load_spec
from hcsynth.errors import HcsynthError

from conftest import make_design, EXAMPLES
from helpers import Oracle, X149, independent_loop


def _closed_loop_stable(sys_loop, k=1.0, delay=0, ts=None):
    """python-control: the unity feedback of k z^-d L(z) is stable (its poles inside |z| = 1)."""
    L = k * sys_loop
    if delay:
        L = L * control.tf([1.0], [1.0] + [0.0] * delay, ts)
    return bool(np.all(np.abs(control.poles(control.feedback(L, 1))) < 1.0))


def gain_edges(orc: Oracle, delay: int) -> tuple[float, float]:
    """The interval of stable loop gains around 1, by eigenvalues alone (1 % steps over six
    decades, then bisection)."""
    out = []
    for sign in (1, -1):
        ks = 1.02 ** (sign * np.arange(1, 700))
        bad = np.zeros(0, dtype=int)
        for a in range(0, len(ks), 64):  # in blocks, up to the first unstable step (the same scan, stopped early)
            r = orc.radii(ks[a:a + 64], delay)
            bad = a + np.nonzero(r >= 1.0)[0]
            if len(bad):
                break
        if not len(bad):
            out.append(math.inf if sign > 0 else 0.0)
            continue
        good, badk = (1.0 if bad[0] == 0 else ks[bad[0] - 1]), ks[bad[0]]
        for _ in range(6):  # 16-fold refinement a round: 2 % -> 1e-9
            grid = np.geomspace(good, badk, 18)[1:-1]
            r = orc.radii(grid, delay)
            bad_i = np.nonzero(r >= 1.0)[0]
            j = int(bad_i[0]) if len(bad_i) else len(grid)
            good, badk = (good if j == 0 else grid[j - 1]), (badk if j == len(grid) else grid[j])
        out.append(good)
    return out[1], out[0]


def check_loop(mg, orc: Oracle, delay: int) -> None:
    """Assert every printed margin of ``mg`` against the oracle's closed loop."""
    r = orc.radius(1.0, delay)
    assert mg.stable == (r < 1.0)
    assert mg.spectral_radius == pytest.approx(r, rel=1e-6, abs=1e-9)
    if not mg.stable:
        assert math.isnan(mg.phase_margin_deg) and math.isnan(mg.gain_margin_db)
        return
    lo, hi = gain_edges(orc, delay)
    if math.isinf(hi):
        assert mg.gain_margin_db == math.inf
    else:
        assert mg.gain_margin_db == pytest.approx(20 * math.log10(hi), abs=0.01)
    if lo == 0.0:
        assert mg.gain_margin_low_db is None
    else:
        assert mg.gain_margin_low_db == pytest.approx(-20 * math.log10(lo), abs=0.01)
    assert mg.phase_margin_deg >= 0.0
    # the integer delay margin: its own number of extra samples is stable, the next is not
    if math.isfinite(mg.delay_margin_int) and not mg.delay_margin_int_bounded:
        e = int(mg.delay_margin_int)
        assert orc.radius(1.0, delay + e) < 1.0
        assert orc.radius(1.0, delay + e + 1) >= 1.0
        assert mg.delay_margin_samples <= e + 1 + 1e-9  # the continuous figure never claims more
    # the modulus margin: within 1e-6 of a refined minimum of |1 + L|
    w = np.logspace(-4, math.log10(math.pi / orc.ts), 1500)
    dist = np.abs(1 + orc.loop(w, delay))
    j = int(np.argmin(dist))
    res = scipy.optimize.minimize_scalar(lambda lw: float(np.abs(1 + orc.loop(np.exp(lw), delay))[0]),
                                         bounds=(math.log(w[max(j - 1, 0)]), math.log(w[min(j + 1, len(w) - 1)])),
                                         method="bounded", options={"xatol": 1e-12})
    assert mg.modulus_margin <= min(res.fun, dist[j]) + 1e-6
    assert mg.modulus_margin >= min(res.fun, dist[j]) - 1e-6
    # the balanced disk margin: alpha = 1 / max |S - 1/2| = min |1 + L| / |1 - (1 + L)/2|, to 1e-6 relative
    L = orc.loop(w, delay)
    f = np.abs(1 + L) / np.abs(1 - 0.5 * (1 + L))
    j = int(np.argmin(f))

    def g(lw):
        Lz = orc.loop(np.exp(lw), delay)[0]
        return float(abs(1 + Lz) / abs(1 - 0.5 * (1 + Lz)))

    res = scipy.optimize.minimize_scalar(g, bounds=(math.log(w[max(j - 1, 0)]), math.log(w[min(j + 1, len(w) - 1)])),
                                         method="bounded", options={"xatol": 1e-12})
    alpha = min(res.fun, f[j])
    assert mg.disk.alpha == pytest.approx(alpha, rel=1e-6) or mg.disk.alpha < alpha  # never above the truth
    assert mg.disk.alpha >= alpha * (1 - 1e-6)


LAWS = {
    "elastic": lambda g: {"model": "elastic", "K": float(g.uniform(300, 3000))},
    "kelvin_voigt": lambda g: {"model": "kelvin_voigt", "K": float(g.uniform(300, 3000)), "b": float(g.uniform(20, 300))},
    "kelvin_boltzmann": lambda g: {"model": "kelvin_boltzmann", "K": float(g.uniform(300, 3000)),
                                   "eta": float(g.uniform(50, 500)), "gamma": float(g.uniform(0.02, 0.2))},
    "hunt_crossley": lambda g: {"model": "hunt_crossley", "K": float(g.uniform(1000, 4000)),
                                "lambda": float(g.uniform(1e4, 8e4)), "beta": float(g.uniform(1.05, 1.6))},
    "qlv": lambda g: {"model": "qlv", "K": float(g.uniform(1000, 4000)), "eta": float(g.uniform(1000, 6000)),
                      "gamma": float(g.uniform(0.2, 1.0)), "beta": float(g.uniform(1.05, 1.6))},
}


def random_spec(g: np.random.Generator, i: int) -> str:
    law = list(LAWS)[i % len(LAWS)]
    contact = LAWS[law](g)
    third = law in ("kelvin_boltzmann", "qlv")
    p = float(g.uniform(2, 20))
    poles = [-p, -p * float(g.uniform(1, 3))] + ([-p * float(g.uniform(3, 8))] if third else [])
    spec = {"name": f"r{i}", "sample_time": float(g.uniform(0.25e-3, 2e-3)),
            "robot": {"velocity_damping": float(g.uniform(0.01, 1.0)), "delay_samples": int(g.integers(0, 5))},
            "contact": contact, "operating_point": {"force": float(g.uniform(1, 20))},
            "design": {"poles": poles},
            "observer": {"Qx": float(10 ** g.uniform(-7, -4)), "Qp": float(10 ** g.uniform(-4, -1)),
                         "R": float(10 ** g.uniform(-3, -1))},
            "simulation": {"delay_samples": int(g.integers(0, 5))}}
    if i % 7 == 3:  # a schedule over the set-point range around the force
        F = spec["operating_point"]["force"]
        spec["operating_point"]["schedule"] = [round(0.5 * F, 3), round(F, 3), round(1.5 * F, 3)]
    return yaml.safe_dump(spec)


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


def _filtered(path, **changes):
    return load_spec(path).replace(reference_filter="plant_zero", **changes)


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


@pytest.mark.parametrize("part", range(4))
def test_margins_of_200_random_specs_equal_the_closed_loops_own(part):
    """GM and lower GM are the eigenvalue-checked gain interval's edges (0.01 dB), the integer
    delay margin's next sample is unstable and its own stable, Lr gives unit static gain on the
    linear plant, the modulus margin is within 1e-6 of a refined minimum, an unstable loop
    prints no margin: for the nominal loop and the loop with the simulation's true delay.
    Four parts of 50 designs each (seeds 21-24), so that the suite's workers share them."""
    g = np.random.default_rng(21 + part)
    loops = designs = 0
    i = 0
    while designs < 50 and i < 150:
        text = random_spec(g, i)
        i += 1
        try:
            d = design(parse_spec(text, source=f"<random {i}>"))
        except HcsynthError:
            continue
        designs += 1
        if d.scheduled:  # the frozen points the tool prints (first, one inside, last), with the true delay
            from hcsynth.control.plant import continuous_plant, discretize
            from hcsynth.physics.linearize import linearize

            from hcsynth.analysis.schedule import frozen_points

            pts = frozen_points(d)
            for p in (pts[0], pts[len(pts) // 2], pts[-1]):
                plant = discretize(continuous_plant(linearize(d.spec.contact, p.force_n), d.spec.velocity_damping),
                                   d.sample_time)
                check_loop(p.margins, Oracle.frozen(d, p.force_n, plant), d.true_delay)
                loops += 1
            continue
        orc = Oracle(d)
        assert Oracle(d, d.discrete).static_gain() == pytest.approx(1.0, rel=1e-7)
        check_loop(d.margins_with_delay(d.delay), orc, d.delay)
        loops += 1
        if d.true_delay != d.delay:
            check_loop(d.margins_with_delay(d.true_delay), orc, d.true_delay)
            loops += 1
    assert designs >= 50, f"only {designs} of {i} random specs could be designed"
    assert loops >= 75


def test_the_design_margins_are_the_design_models():
    """Design.margins (the design model with its delay buffer) equals the undelayed plant with
    the designed delay in the loop: the same loop, two realizations."""
    d = design(parse_spec(X149, source="<x149>"))
    a, b = d.margins, d.margins_with_delay(d.delay)
    assert a.gain_margin_db == pytest.approx(b.gain_margin_db, abs=1e-6)
    assert a.phase_margin_deg == pytest.approx(b.phase_margin_deg, abs=1e-6)
    assert a.delay_margin_int == b.delay_margin_int


@pytest.mark.parametrize("example", ["qlv-p5", "paper-kb-p5", "paper-hc-p5", "hc-p5-heartbeat-model"])
def test_only_true_phase_crossovers_are_listed(example):
    """Issue 21 item 4: design --json listed 218 phase crossovers between 1e-4 and 1.5e-4 rad/s
    for qlv-p5 (rounding flipping a type-2 loop's phase around -180 deg). Each listed one is a
    real crossing of the negative real axis: L there is real and negative (the oracle's own
    response), and Im L changes sign across it. The heart-beat model's tones put poles on the
    unit circle, where Im L changes sign through infinity: not a crossover (it was listed at the
    2.4 Hz tone, 15.08 rad/s)."""
    from conftest import EXAMPLES

    from hcsynth import load_spec

    d = design(load_spec(EXAMPLES / f"{example}.yaml"))
    mg = d.margins_with_delay(d.delay)
    orc = Oracle(d)
    assert 1 <= len(mg.phase_crossovers_rad_s) <= 4
    for w in mg.phase_crossovers_rad_s:
        L = orc.loop(np.array([w]), d.delay)[0]
        assert L.real < 0 and abs(L.imag) <= 1e-6 * abs(L)
        if w < math.pi / d.sample_time * (1 - 1e-9):
            side = orc.loop(np.array([w * (1 - 1e-4), w * (1 + 1e-4)]), d.delay).imag
            assert side[0] * side[1] < 0


def test_the_disk_margin_formulas_and_the_skew_that_is_the_modulus_margin():
    """Seiler, Packard and Gahinet (2020): the balanced disk (sigma = 0) of size alpha has the gain
    interval [(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)] and phase margin 2 atan(alpha/2);
    sigma = 1 is the modulus margin's disk (alpha = min |1 + L|, phase 2 asin(alpha/2))."""
    from hcsynth.control.margins import DiskMargin, loop_margins

    from conftest import EXAMPLES

    from hcsynth import load_spec

    k = DiskMargin.of(0.8, 0.0, 1.0)
    assert k.gain == pytest.approx(((2 - 0.8) / 2.8, 2.8 / 1.2)) and k.phase_deg == pytest.approx(
        math.degrees(2 * math.atan(0.4)))
    d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    one = loop_margins(d.loop(), sigma=1.0)
    assert one.disk.alpha == pytest.approx(one.modulus_margin, rel=1e-9)
    assert one.disk.phase_deg == pytest.approx(math.degrees(2 * math.asin(one.modulus_margin / 2)), rel=1e-9)
    assert one.disk.gain == pytest.approx((1 / (1 + one.modulus_margin), 1 / (1 - one.modulus_margin)))
    # the disk's gains and phase are inside the loop's own margins (a disk is a subset of what is tolerated)
    mg = d.margins
    assert mg.gain_interval[0] < mg.disk.gain[0] < 1 < mg.disk.gain[1] < mg.gain_interval[1]
    assert mg.disk.phase_deg < mg.phase_margin_deg


def test_the_filter_leaves_the_loop_and_its_margins_alone():
    base = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    filt = design(_filtered(EXAMPLES / "paper-hc-p5.yaml"))
    assert filt.margins == base.margins and np.array_equal(filt.L, base.L) and filt.Lr == base.Lr


def test_the_compensators_partial_fractions_equal_its_linear_solve():
    """The crossover and minimum searches evaluate the shared compensator as partial fractions
    (Loops._modal); at random points per loop they equal the linear solve per point to 1e-12,
    and a compensator whose eigenvectors are ill conditioned falls back to the solve."""
    from hcsynth.control import margins as mg

    for name in ("paper-hc-p5", "paper-kb-p5", "hc-p5-delay3"):
        d = design(load_spec(EXAMPLES / f"{name}.yaml"))
        loops = mg.Loops.of(d.loop())
        assert loops._modal is not None
        rng = np.random.default_rng(1)
        w = np.exp(rng.uniform(np.log(1e-3), np.log(np.pi / d.sample_time), (1, 64)))
        fast = loops.response(w, rows=[0])
        mu, res, feed, ok = loops._modal
        assert ok.all()
        object.__setattr__(loops, "_modal_value", (mu, res, feed, ~ok))  # the solve per point
        slow = loops.response(w, rows=[0])
        assert np.max(np.abs(fast - slow) / np.abs(slow)) < 1e-12, name
    # a scheduled controller frozen at each loop's set-point: one compensator per loop
    from hcsynth.analysis.schedule import frozen_compensator

    d = design(load_spec(EXAMPLES / "hc-p5-scheduled.yaml"))
    ref = d.loop()
    forces = np.linspace(2.0, 20.0, 7)
    frozen = [frozen_compensator(d, float(f)) for f in forces]
    M, K, La = (np.stack([f[k] for f in frozen]) for k in range(3))
    n = len(forces)
    loops = mg.Loops(M=M, K=K, La=La, Phi=np.broadcast_to(ref.Phi, (n,) + ref.Phi.shape),
                     Gamma=np.broadcast_to(ref.Gamma[:, 0], (n, ref.Gamma.shape[0])), C=ref.C[0], ts=ref.ts,
                     gain=np.ones(n), delay=np.zeros(n, int))
    grid = np.logspace(-3, np.log10(np.pi / ref.ts), 300)
    fast = loops.response(grid)
    mu, res, feed, ok = loops._modal
    assert ok.any()  # (at some grid forces the compensator's eigenvectors are too ill-conditioned: solved)
    object.__setattr__(loops, "_modal_value", (mu, res, feed, ok & (np.arange(n) % 2 == 0)))  # half by solves
    half = loops.response(grid)
    object.__setattr__(loops, "_modal_value", (mu, res, feed, np.zeros_like(ok)))  # every loop by solves
    slow = loops.response(grid)
    assert np.max(np.abs(fast - slow) / np.abs(slow)) < 1e-11 and np.max(np.abs(half - slow) / np.abs(slow)) < 1e-11
    M = np.array([[0.5, 1.0], [0.0, 0.5]])  # a Jordan block: no basis of eigenvectors
    lp = mg.Loops(M=M, K=np.array([[1.0], [1.0]]), La=np.array([[1.0, 0.0]]), Phi=np.eye(2)[None] * 0.9,
                  Gamma=np.ones((1, 2)), C=np.array([1.0, 0.0]), ts=1e-3, gain=np.ones(1), delay=np.zeros(1, int))
    assert not lp._modal[3].any()


def test_a_narrow_dip_of_1_plus_L_between_grid_points_is_found_at_its_closed_loop_pole():
    """Near its lower gain limit the paper's loop has a closed-loop pole pair just inside the unit
    circle: |1 + L| dips far below what a coarse grid sees. The analysis searches around every
    such pole, so 40 grid points give the modulus and disk margins of a refined minimum (scipy,
    on the oracle's loop) to 1e-9."""
    import dataclasses

    from hcsynth.control.margins import Loops, margin_arrays

    d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    loop = d.loop()
    k_low = d.margins.gain_interval[0]
    near = dataclasses.replace(loop, gain=1.01 * k_low)
    coarse = margin_arrays(Loops.of(near), points=40)
    w = np.logspace(-4, math.log10(math.pi / loop.ts), 40)
    orc = Oracle(d)
    grid_min = float(np.min(np.abs(1 + 1.01 * k_low * orc.loop(w, 0))))
    pole = near.closed_loop_matrix()
    ev = np.linalg.eigvals(pole)
    top = ev[np.argmax(np.abs(ev) * (ev.imag > 0))]
    wp = abs(np.angle(top)) / loop.ts
    res = scipy.optimize.minimize_scalar(lambda lw: float(np.abs(1 + 1.01 * k_low * orc.loop(np.exp(lw), 0))[0]),
                                         bounds=(math.log(wp / 1.2), math.log(wp * 1.2)), method="bounded",
                                         options={"xatol": 1e-13})
    assert grid_min > 20 * res.fun  # the grid alone misses the dip
    assert coarse.stable[0] and coarse.modulus_margin[0] == pytest.approx(res.fun, rel=1e-7)
    # never above the truth beyond the dip's own rounding (1 + L cancels: eps |L| / |1 + L| ~ 1e-13 here,
    # on a response itself good to ~1e-14)
    assert coarse.modulus_margin[0] <= res.fun * (1 + 1e-10)
    dense = margin_arrays(Loops.of(near), points=8000)
    assert coarse.modulus_margin[0] == pytest.approx(dense.modulus_margin[0], rel=1e-9)
    assert coarse.disk_alpha[0] == pytest.approx(dense.disk_alpha[0], rel=1e-9)


def test_the_resonances_of_roots_near_the_unit_circle_get_points_at_every_scale():
    """A root at radius 0.999 (width 0.001 / 0.3 in log w) narrower than three cells gets points
    on both sides from a cell down to an eighth of its width, and its own frequency; a tone on the
    circle down to 1e-12; a wide, a real and a lower-half-plane root none."""
    from hcsynth.control.margins import FEATURE_FINEST, _resonances

    ts, step = 1e-3, 0.05
    pts = _resonances(np.array([0.999 * np.exp(0.3j)]), ts, step)
    rel = np.log(pts / (0.3 / ts))
    width = 0.001 / 0.3
    assert np.any(rel == 0.0) and rel.max() == pytest.approx(step) and rel.min() == pytest.approx(-step)
    pos = np.sort(rel[rel > 0])
    assert pos[0] <= width / 8 and pos[0] > width / 16 and np.allclose(pos[1:] / pos[:-1], 2.0)
    tone = np.log(_resonances(np.array([np.exp(0.3j)]), ts, step) / (0.3 / ts))
    assert not np.any(tone == 0.0) and np.min(np.abs(tone)) <= 2 * FEATURE_FINEST
    assert len(_resonances(np.array([0.9 * np.exp(0.3j), 0.999, 0.999 * np.exp(-0.3j)]), ts, step)) == 0


def test_a_tones_resonance_keeps_the_coarse_grids_margins_those_of_the_dense_one(monkeypatch):
    """An internal model of the heart beat puts compensator poles on the unit circle, where |L| is
    unbounded: crossover pairs close to each tone. With the points the grid adds across those
    resonances, robustness's grid gives every drawn loop the dense grid's margins (1e-9); without
    them it misses crossovers and overstates the phase and delay margins of some loops (their gain
    margins, checked by eigenvalues, stay right)."""
    from hcsynth.analysis import true_loop
    from hcsynth.control import margins
    from hcsynth.robust.sampling import draw_samples

    spec = load_spec(EXAMPLES / "hc-p5-heartbeat-model.yaml").replace(uncertainty={
        "tissue": {"model": "hunt_crossley", "K": {"dist": "uniform", "low": 1000, "high": 3000}},
        "robot": {"gain": {"dist": "uniform", "low": 0.6, "high": 1.4},
                  "delay_samples": {"dist": "choice", "values": [0, 1, 2]}},
        "reference": {"final": {"dist": "uniform", "low": 2.0, "high": 15.0}}})
    d = design(spec)
    s = draw_samples(spec.uncertainty, np.arange(120), "beta")
    coarse = true_loop.linear_analysis(d, s)
    with monkeypatch.context() as m:
        m.setattr(true_loop, "POINTS", 8000)
        dense = true_loop.linear_analysis(d, s)
    with monkeypatch.context() as m:
        m.setattr(margins, "FEATURE_CELLS", 0.0)
        blind = true_loop.linear_analysis(d, s)
    for k in ("phase_margin_deg", "delay_margin_samples", "gain_margin_db", "disk_alpha"):
        a, b = coarse[k], dense[k]
        assert np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a, b, rtol=1e-9, atol=0, equal_nan=True), k
    assert np.isfinite(dense["phase_margin_deg"]).sum() > 100
    over = blind["phase_margin_deg"] > dense["phase_margin_deg"] + 1.0
    assert over.sum() >= 2
    # the gain margins stay right even then: the eigenvalue checks at the edges fail and the scan finds them
    assert np.allclose(blind["gain_margin_db"], dense["gain_margin_db"], rtol=0, atol=1e-6, equal_nan=True)


def test_the_gain_edges_pass_over_a_critical_gain_that_is_not_a_boundary():
    """From 1 outwards, an edge is the first critical gain whose just-outside gain is unstable:
    fed the paper loop's two true critical gains with two that are not boundaries (stable on both
    sides) in between, the edges are still the true ones (their own frequencies kept); a critical
    gain of exactly 1 hands the loop to the eigenvalue scan, which finds the same edges."""
    from hcsynth.control.margins import Loops, _gain_edges

    d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    m = d.margins
    k_lo, k_hi = m.gain_interval
    loops = Loops.of(d.loop())
    stable = np.array([True])
    rows = np.zeros(4, dtype=int)
    k = np.array([k_hi, 0.5, 2.0, k_lo])
    w = np.array([m.phase_crossover_rad_s, 1.0, 2.0, m.gain_margin_low_rad_s])
    lo, wl, hi, wh, scanned = _gain_edges(loops, rows, k, w, stable)
    assert (lo[0], hi[0]) == (k_lo, k_hi) and (wl[0], wh[0]) == (w[3], w[0]) and not scanned[0]
    assert loops.spectral_radius(np.array([0.5, 2.0]), rows=np.zeros(2, dtype=int)).max() < 1.0  # inside the interval
    lo, wl, hi, wh, scanned = _gain_edges(loops, np.zeros(3, dtype=int), np.array([k_lo, 1.0, k_hi]),
                                          np.array([1.0, 2.0, 3.0]), stable)
    assert scanned[0] and np.isnan(wl[0]) and np.isnan(wh[0])
    assert lo[0] == pytest.approx(k_lo, rel=1e-9) and hi[0] == pytest.approx(k_hi, rel=1e-9)
    # the upper crossing missed (only one at twice the true edge): its inside check fails, the scan decides both
    # edges, whatever the lower side's walk found meanwhile
    lo, wl, hi, wh, scanned = _gain_edges(loops, np.zeros(3, dtype=int), np.array([0.5 * k_lo, k_lo, 2.0 * k_hi]),
                                          np.array([1.0, 2.0, 3.0]), stable)
    assert scanned[0] and np.isnan(wl[0]) and np.isnan(wh[0])
    assert lo[0] == pytest.approx(k_lo, rel=1e-9) and hi[0] == pytest.approx(k_hi, rel=1e-9)
    # two loops at once, one scanned and one walked: each its own edges (the checks' order kept per loop)
    two = Loops(M=loops.M, K=loops.K, La=loops.La, Phi=np.repeat(loops.Phi, 2, axis=0),
                Gamma=np.repeat(loops.Gamma, 2, axis=0), C=loops.C, ts=loops.ts, gain=np.ones(2),
                delay=np.zeros(2, dtype=int))
    lo, wl, hi, wh, scanned = _gain_edges(two, np.array([0, 0, 1, 1]), np.array([k_lo, 2.0 * k_hi, k_lo, k_hi]),
                                          np.array([1.0, 2.0, 3.0, 4.0]), np.array([True, True]))
    assert scanned.tolist() == [True, False] and (lo[1], hi[1], wl[1], wh[1]) == (k_lo, k_hi, 3.0, 4.0)
    assert lo[0] == pytest.approx(k_lo, rel=1e-9) and hi[0] == pytest.approx(k_hi, rel=1e-9)
    # no critical gain at all: an interval without edges (0, inf), no eigenvalue problem needed
    lo, _, hi, _, scanned = _gain_edges(loops, np.zeros(0, dtype=int), np.zeros(0), np.zeros(0), stable)
    assert (lo[0], hi[0], scanned[0]) == (0.0, math.inf, False)


def test_the_grid_read_in_blocks_gives_the_same_bits_as_whole(monkeypatch):
    """margin_arrays reads the grid's response in blocks of loops (BLOCK_POINTS, for the cache):
    one loop a block, a few, and all at once give every figure of every loop bit for bit, stable
    and unstable loops of a box with delays, and a scheduled controller's own compensators."""
    from hcsynth.analysis import true_loop
    from hcsynth.control import margins as mg
    from hcsynth.robust.sampling import draw_samples

    for name in ("robust-hc-p5", "hc-p5-scheduled"):
        d = design(load_spec(EXAMPLES / f"{name}.yaml"))
        samples = draw_samples(d.spec.uncertainty, np.arange(150), "beta")
        runs = []
        for points in (1, 7 * 300, 10**9):
            monkeypatch.setattr(mg, "BLOCK_POINTS", points)
            runs.append(true_loop.linear_analysis(d, samples))
        assert 0 < runs[0]["linear_stable"].sum() < 150 or name != "robust-hc-p5"
        for other in runs[1:]:
            for k, v in runs[0].items():
                assert np.array_equal(np.asarray(v), np.asarray(other[k]), equal_nan=True), (name, k)


def test_a_minimum_at_nyquist_and_one_just_inside_it_are_each_found():
    """The refinement of a grid minimum at the grid's last point (Nyquist) over the last cell: where
    the distance falls all the way to Nyquist it is the value there, else the minimum inside the
    cell, also where the cell holds a hump and a dip (a 12-point grid's wide last cell: a draft that
    skipped the search when one step inside Nyquist was higher missed 61 dips in 163); either way
    no point of a dense scan of the cell is lower, for the modulus margin's distance and the disk's."""
    from hcsynth.analysis import true_loop
    from hcsynth.control import margins as mg
    from hcsynth.robust.sampling import draw_samples

    d = design(load_spec(EXAMPLES / "robust-hc-p5.yaml"))
    samples = draw_samples(d.spec.uncertainty, np.arange(400), "beta")
    captured = []
    real = true_loop.margin_arrays
    true_loop.margin_arrays = lambda loops, **kw: captured.append(loops) or real(loops, **kw)
    try:
        true_loop.linear_analysis(d, samples)
    finally:
        true_loop.margin_arrays = real
    at_end = inside = 0
    for loops, points in ((lp, p) for lp in captured for p in (true_loop.POINTS, 12)):  # 12: a wide last cell
        w = mg._grid(loops, points)
        L = loops.grid_response(loops.on_grid(w), np.arange(len(loops)))
        for c in (0.0, -0.5):
            _, _, _, lr, lj = mg._grid_minima(L, (c,))[0]
            rows = np.unique(lr[lj == len(w) - 1])  # a local minimum at Nyquist
            if not len(rows):
                continue
            end = mg._distance(L[rows, -1], c)
            stable = np.zeros(len(loops), dtype=bool)
            stable[rows] = True
            minima = [(rows, np.full(len(rows), len(w) - 1), end ** 2, rows, np.full(len(rows), len(w) - 1))]
            value, freq = mg._modulus(loops, minima, w, stable, cs=(c,))[0]
            scan = np.exp(np.linspace(np.log(w[-2]), np.log(w[-1]), 4001))
            dense = mg._distance(loops.response(np.broadcast_to(scan, (len(rows), len(scan))), rows=rows), c).min(axis=1)
            assert np.all(value[rows] <= dense * (1 + 1e-9)) and np.all(value[rows] <= end), (value[rows], dense)
            at_end += int(np.sum(freq[rows] == w[-1]))
            inside += int(np.sum(freq[rows] < w[-1]))
    assert at_end > 0 and inside > 0, (at_end, inside)
