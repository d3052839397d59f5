"""hcsynth/sim/simulate.py: one closed loop on the tissue."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hcsynth import metrics
from hcsynth.physics.laws import Contact
from hcsynth.sim.simulate import Tissue, simulate

from conftest import HC_TISSUE, example_paths, make_design, CONTACTS
from helpers import hc_surface_loop


EXAMPLES = [p.stem for p in example_paths()]


P = {k: v for k, v in CONTACTS["qlv"].items() if k != "model"}


QLV = Contact("qlv", P)


@pytest.mark.parametrize("name", EXAMPLES)
def test_each_example_tracks_its_step_to_under_one_percent(name, example_designs):
    from hcsynth.analysis.true_loop import true_loop_stable

    d = example_designs[name]
    tr = simulate(d)
    ref = d.spec.simulation.reference
    m = metrics(tr, ref)
    if not true_loop_stable(d):  # an example of what breaks (hc-p5-20n-delay1): it must not track
        assert np.std(tr.F[-1000:]) > 0.1 * ref.final, name
        return
    assert abs(m["final_error_n"]) < 0.01 * ref.final
    # the initial level too, just before the step. Not for a Kelvin-Boltzmann observer started
    # at xa = [y0, 0, 0, 0] (the default, docs/method.md): the rest state has x2 = (Kv + 1/gamma) y0,
    # and the slow p = 2 design loses contact for most of the first second recovering from it.
    # With observer.initial_state: rest (kb-p2-rest-init) it holds the level like the others.
    # (a step at 0 s has no sample before it: hc-p5-lifecycle approaches the tissue from free space)
    if ref.step_time > 0 and not (d.spec.contact.model == "kelvin_boltzmann" and d.spec.observer.initial_state == "zero"):
        k = int(ref.step_time / d.sample_time) - 1
        assert abs(tr.F[k] - ref.initial) < 0.01 * ref.initial + 0.01
    assert m["rise_time_s"] is not None and m["rise_time_s"] > 0


@pytest.mark.parametrize("name", ["paper-hc-p2", "paper-hc-p5", "paper-hc-p8"])
def test_hc_design_still_tracks_a_tissue_30_percent_stiffer(name, example_designs):
    d = example_designs[name]
    stiff = Contact("hunt_crossley", {"K": 1.3 * HC_TISSUE["K"], "lambda": HC_TISSUE["lambda"],
                                      "beta": HC_TISSUE["beta"]})
    tr = simulate(d, tissue=stiff)
    m = metrics(tr, d.spec.simulation.reference)
    assert abs(m["final_error_n"]) < 0.05  # 1 % of 5 N
    nominal = simulate(d)
    assert np.max(np.abs(tr.F - nominal.F)) > 1e-3  # the tissue really is another one
    assert m["overshoot_n"] < 0.05


def test_noise_with_a_fixed_seed_is_reproducible_and_changes_with_the_seed():
    d = make_design()
    a = simulate(d, noise_std=0.01, seed=7)
    b = simulate(d, noise_std=0.01, seed=7)
    c = simulate(d, noise_std=0.01, seed=8)
    assert np.array_equal(a.F, b.F) and np.array_equal(a.u, b.u)
    assert not np.array_equal(a.F, c.F)
    assert np.std(a.y - a.F) == pytest.approx(0.01, rel=0.1)


@pytest.mark.parametrize("contact", [Contact("hunt_crossley", {"K": 2000.0, "lambda": 40000.0, "beta": 1.23}),
                                     Contact("kelvin_boltzmann", {"K": 636.05, "eta": 156.92, "gamma": 0.052})])
def test_one_sample_is_integrated_exactly(contact):
    """The exact ZOH transition equals a tight numerical integration of xdd = U - Kv xd (+ KB)."""
    kv, ts, U = 0.05, 1e-3, 0.7
    tis = Tissue(contact, kv, ts)
    s0 = tis.rest_state(0.5) + (np.array([0.0, 0.01, 0.0]) if tis.contact.lag else np.array([0.0, 0.01]))
    p = contact.params

    def f(t, s):
        ds = [s[1], U - kv * s[1]]
        if tis.contact.lag:
            ds.append((p["K"] * s[0] + p["eta"] * s[1] - s[2]) / p["gamma"])
        return ds

    sol = solve_ivp(f, (0, ts), s0, rtol=1e-13, atol=1e-16, method="DOP853")
    assert np.allclose(tis.advance(s0, U), sol.y[:, -1], rtol=1e-10, atol=1e-15)


def test_tissue_never_pulls_and_is_zero_out_of_contact():
    tis = Tissue(Contact("hunt_crossley", {"K": 2000.0, "lambda": 40000.0, "beta": 1.23}), 0.05, 1e-3)
    assert tis.force(np.array([-0.001, -1.0])) == 0.0
    assert tis.force(np.array([0.001, -10.0])) == 0.0  # damping would pull: clipped at 0
    assert tis.force(np.array([0.001, 0.0])) == pytest.approx(2000 * 0.001**1.23)


def test_kelvin_boltzmann_tissue_is_supported():
    d = make_design("kelvin_boltzmann")
    tr = simulate(d, tissue=Contact("kelvin_boltzmann", {"K": 636.05, "eta": 156.92, "gamma": 0.052}))
    assert abs(tr.F[-1] - 5.0) < 0.05


def test_rest_initial_state_is_the_plant_at_rest_and_keeps_contact():
    """observer.initial_state: rest starts the observer where A x = 0 with x1 = y0; the KB p = 2
    design then holds the initial force instead of pulling off the tissue (zero start)."""
    from hcsynth.lower.model import initial_weights

    obs = {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "initial_state": "rest"}
    rest = make_design("kelvin_boltzmann", [-2.0, -2.0, -10.0], observer=obs)
    zero = make_design("kelvin_boltzmann", [-2.0, -2.0, -10.0])
    w = np.array(initial_weights(rest))
    assert w[0] == 1.0 and w[-1] == 0.0
    assert np.allclose(rest.plant.A @ w[:-1], 0.0, atol=1e-12)  # at rest: x' = A x + B 0 = 0
    assert initial_weights(zero) == (1.0, 0.0, 0.0, 0.0)
    tissue = Contact("hunt_crossley", dict(HC_TISSUE))
    a, b = simulate(rest, tissue=tissue), simulate(zero, tissue=tissue)
    k = int(0.5 / rest.sample_time) - 1
    assert np.min(a.F[:k]) > 0.45 and abs(a.F[k] - 0.5) < 0.01
    assert np.min(b.F[:k]) == 0.0  # the method's zero start loses contact on this design
    assert rest.spec.sha256() != zero.spec.sha256()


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


def test_a_retreating_surface_is_chased_and_hit_again_as_an_independent_loop_says(tmp_path):
    """Issue 26, item 1: the surface recedes 10 mm in 20 ms at 3 s (a recorded trajectory); the
    tool's loop equals an independent one at every sample (to 1e-7 N: the impact amplifies the
    last-bit difference of the two axis integrations, 1e-9 N before it), the contact is lost,
    found again, and the re-contact peak is that loop's."""
    import yaml

    from hcsynth import design, spec_from_dict
    from hcsynth.analysis.safety import safety
    from conftest import EXAMPLES

    (tmp_path / "r.csv").write_text("t,x\n0,0\n3.0,0\n3.02,0.01\n")
    data = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())
    data["simulation"].update(duration=3.5, surface={"file": "r.csv"})
    data["limits"]["force_max"] = 30.0
    spec_path = tmp_path / "s.yaml"
    spec_path.write_text(yaml.safe_dump(data))
    d = design(spec_from_dict(data, source=str(spec_path)))
    tr = simulate(d)
    t = np.arange(3500) * 1e-3
    xs = np.interp(t, [0, 3.0, 3.02], [0, 0, 0.01])
    vs = np.where((t >= 3.0) & (t < 3.02), 0.01 / 0.02, 0.0)
    x0 = (0.5 / 2000.0) ** (1 / 1.23)
    F = hc_surface_loop(d, xs, vs, x0, 0.0, 3500)
    assert np.max(np.abs(tr.F - F)) < 1e-7 and np.max(np.abs(tr.F - F)[:3000]) < 1e-9
    assert np.array_equal(tr.surface, xs)
    sf = safety(tr, d)
    gone = np.nonzero(F == 0.0)[0]
    assert sf["contact_loss"] and len(gone) and 3.0 <= t[gone[0]] < 3.02
    assert sf["n_recontacts"] == 1 and sf["recontacts"][0]["t_s"] == pytest.approx(t[gone[-1] + 1])
    assert sf["recontacts"][0]["peak_n"] == pytest.approx(np.max(F[gone[-1] + 1:]), abs=1e-7)
    assert sf["recontacts"][0]["peak_n"] > 2 * 5.0  # chasing the surface, the design hits it hard


def test_a_free_start_and_a_moving_surface_as_the_independent_loop_says():
    """start: free, 5 mm before a surface moving 1 mm at 1.2 Hz: the robot starts at rest at
    x_surf(0) - gap, the contact is made once, and every force equals the independent loop's."""
    from hcsynth import design
    from hcsynth.analysis.safety import safety
    from hcsynth.sim.metrics import HOLD_AFTER_S
    from conftest import EXAMPLES
    from hcsynth import load_spec

    spec = load_spec(EXAMPLES / "paper-hc-p5.yaml").replace(simulation={
        "start": "free", "gap": 0.005, "duration": 4.0, "surface": {"motion": [{"amplitude": 0.001, "frequency": 1.2,
                                                                             "phase": 0.5}]}})
    d = design(spec)
    tr = simulate(d)
    t = np.arange(4000) * 1e-3
    w = 2 * math.pi * 1.2
    xs, vs = 0.001 * np.sin(w * t + 0.5), 0.001 * w * np.cos(w * t + 0.5)
    F = hc_surface_loop(d, xs, vs, xs[0] - 0.005, 0.0, 4000)
    assert np.max(np.abs(tr.F - F)) < 1e-7  # the impact amplifies the axes' last-bit difference
    assert tr.x[0] == xs[0] - 0.005 and tr.F[0] == 0.0
    sf = safety(tr, d)
    first = int(np.argmax(F > 0))
    assert sf["contact_time_s"] == pytest.approx(t[first]) and sf["n_recontacts"] == 0
    hold = t >= spec.simulation.reference.step_time + HOLD_AFTER_S
    err = F[hold] - 5.0
    h = metrics(tr, spec.simulation.reference)
    assert h["hold_rms_error_n"] == pytest.approx(math.sqrt(np.mean(err ** 2)), rel=1e-6)
    assert h["hold_max_error_n"] == pytest.approx(np.max(np.abs(err)), rel=1e-6)
    assert not sf["static_error"]  # not judged while the surface moves
    short = simulate(d, duration=2.0)
    m_short = metrics(short, spec.simulation.reference)
    assert m_short["hold_rms_error_n"] is None and m_short["hold_max_error_n"] is None


def test_the_batch_runs_the_surface_and_the_start_as_the_single_loop():
    """Lane for lane the batch (numpy) equals the single loop with a moving surface and a free start."""
    from hcsynth import design, load_spec
    from hcsynth.sim.batch import simulate_batch
    from conftest import EXAMPLES

    spec = load_spec(EXAMPLES / "paper-hc-p5.yaml").replace(simulation={
        "start": "free", "duration": 3.0, "surface": {"motion": [{"amplitude": 0.002, "frequency": 0.3}]}})
    d = design(spec)
    K = np.array([1800.0, 2000.0, 2300.0])
    res = simulate_batch(d, "hunt_crossley", {"K": K, "lambda": np.full(3, 40000.0), "beta": np.full(3, 1.23)},
                         keep=(0, 1, 2))
    for i in range(3):
        tr = simulate(d, tissue=Contact("hunt_crossley", {"K": float(K[i]), "lambda": 40000.0, "beta": 1.23}))
        assert np.array_equal(res.kept[i]["F"], tr.F)


def test_the_hold_error_under_a_heartbeat_tone_is_the_independent_loops_and_grows_with_a_slow_observer():
    """docs/method.md: 1 mm at 1.2 Hz, the paper's observer (Qp = 1e-2) against a delay-robust
    one (Qp = 1e-6): the tool's hold error equals the independent loop's, and the slow observer
    leaves several times more error (the case issue 26's internal model is for)."""
    from hcsynth import design, load_spec
    from conftest import EXAMPLES

    t = np.arange(6000) * 1e-3
    w = 2 * math.pi * 1.2
    xs, vs = 0.001 * np.sin(w * t), 0.001 * w * np.cos(w * t)
    x0 = (0.5 / 2000.0) ** (1 / 1.23)
    rms = {}
    for qp in (1e-2, 1e-6):
        spec = load_spec(EXAMPLES / "paper-hc-p5.yaml").replace(
            observer={"Qp": qp}, limits={"force_max": 60.0},
            simulation={"surface": {"motion": [{"amplitude": 0.001, "frequency": 1.2}]}})
        d = design(spec)
        tr = simulate(d)
        F = hc_surface_loop(d, xs, vs, x0, vs[0], 6000)
        hold = t >= 2.5
        rms[qp] = math.sqrt(np.mean((F[hold] - 5.0) ** 2))
        assert metrics(tr, spec.simulation.reference)["hold_rms_error_n"] == pytest.approx(rms[qp], rel=1e-6)
    assert 0.01 < rms[1e-2] < 0.03 and rms[1e-6] > 5 * rms[1e-2]


@pytest.mark.parametrize("law", ["kelvin_boltzmann", "qlv"])
def test_a_lag_law_follows_a_moving_surface_as_a_tight_ode_says(law):
    """Issue 26, item 1 for the lag laws: the force state follows the indentation x - x_surf.
    Against an ODE of axis and law on a 0.5 mm, 1.2 Hz surface (push-and-release commands):
    to 1e-6 of the force with the surface as the method holds it over a sample (linear), and
    to 1e-5 with the true sinusoid."""
    ts, kv = 1e-3, 0.05
    contact = QLV if law == "qlv" else Contact(law, {"K": 636.05, "eta": 156.92, "gamma": 0.052})
    tis = Tissue(contact, kv, ts)
    n = 1000
    w, a = 2 * math.pi * 1.2, 0.0005
    t = np.arange(n + 1) * ts
    xs = a * np.sin(w * t)
    s = tis.rest_state(0.5)
    s[0], s[1] = s[0] + xs[0], a * w  # riding on the surface at t = 0
    U = np.concatenate([np.full(200, 2.0), np.full(300, -1.0), np.zeros(500)])
    Fs = [tis.force(s, xs[0], a * w)]
    for k, u in enumerate(U):
        s = tis.advance(s, u, (xs[k], xs[k + 1]))
        Fs.append(tis.force(s, xs[k + 1], a * w * math.cos(w * t[k + 1])))
    p = contact.params

    def rhs(x, xd):
        if law == "qlv":
            return p["K"] * x ** p["beta"] + p["eta"] * p["beta"] * x ** (p["beta"] - 1) * xd
        return p["K"] * x + p["eta"] * xd

    def f(linear):
        def g(tt, z):
            k = min(int(tt / ts), n - 1)
            if linear:  # the surface as a straight line over the sample
                sx = xs[k] + (xs[k + 1] - xs[k]) * (tt / ts - k)
                sv = (xs[k + 1] - xs[k]) / ts
            else:
                sx, sv = a * math.sin(w * tt), a * w * math.cos(w * tt)
            x, xd, F = z
            return [xd, U[k] - kv * xd, (rhs(x - sx, xd - sv) - F) / p["gamma"]]
        return g

    z0 = [float(s0) for s0 in (tis.rest_state(0.5)[0] + xs[0], a * w, 0.5)]
    for linear, tol in ((True, 1e-6), (False, 1e-5)):
        sol = solve_ivp(f(linear), (0, t[-1]), z0, t_eval=t, rtol=1e-11, atol=1e-13, max_step=ts / 4)
        assert np.max(np.abs(np.array(Fs) - sol.y[2])) < tol * np.max(sol.y[2]), (law, linear)
    still = tis.rest_state(0.5)  # the same commands on a still surface: another force
    Fstill = [tis.force(still)]
    for u in U:
        still = tis.advance(still, u)
        Fstill.append(tis.force(still))
    assert np.max(np.abs(np.array(Fs) - np.array(Fstill))) > 1e-2 * np.max(Fstill)


class _TextbookLifeCycle:
    """The life cycle written from docs/method.md apart from the tool's lowering: the AOB as
    predict, correct, control on the design's matrices; out of contact the command that takes
    the velocity v (v(k+1) = a v + b U, a = exp(-Kv Ts)) to v_a with the pole exp(-Ts/tau); the
    counters; the engage xa0 = y, p = Lr y - L x - u."""

    def __init__(self, d):
        self.d, life = d, d.spec.lifecycle
        self.life = life
        kv, h = d.spec.velocity_damping, d.sample_time
        self.a = math.exp(-kv * h)
        self.b = (1 - self.a) / kv
        z = math.exp(-h / life.approach_time_constant)
        self.cv, self.c0 = (z - self.a) / self.b, (1 - z) * life.approach_velocity / self.b
        self.modes = []

    def init(self, y0):
        self.xa = np.zeros(self.d.augmented)
        self.xa[0] = y0
        self.u, self.v, self.count = 0.0, 0.0, 0
        self.mode = "contact" if y0 >= self.life.contact_force else "approach"

    def step(self, y, r):
        d, life = self.d, self.life
        if self.mode == "contact":
            xp = d.Phi_a @ self.xa + d.Gamma_a[:, 0] * self.u
            xa = xp + d.kalman_gain[:, 0] * (y - xp[0])
            self.xa, u = xa, float(d.Lr * r - d.L_aug[0] @ xa)
        else:
            u = self.cv * self.v + self.c0
        self.u = min(50.0, max(-50.0, u))
        self.v = self.a * self.v + self.b * self.u
        if self.mode == "approach":
            self.count = self.count + 1 if y >= life.contact_force else 0
            if self.count >= life.contact_samples:
                self.mode, self.count = "contact", 0
                self.xa[:] = 0.0
                self.xa[0] = y
                self.xa[d.order] = d.Lr * y - d.L_aug[0, 0] * y - self.u
        elif self.mode == "contact":
            self.count = self.count + 1 if y < life.loss_force else 0
            if self.count >= life.loss_samples:
                self.mode, self.count = "lost", 0
        else:
            self.mode = "approach"
        self.modes.append(self.mode)
        return self.u


def test_the_life_cycle_approaches_loses_and_finds_the_surface_again_as_an_independent_loop_says():
    """Issue 26's goals on examples/hc-p5-lifecycle.yaml (the paper's design, 5 mm before the
    tissue, the surface retreating 10 mm in 20 ms at 3 s): the approach at 10 mm/s peaks at most
    6 N and settles without a fault; the loss is detected, contact found again, the re-contact
    peaks at most 6 N (the stretch goal; the paper's design without the life cycle peaks above
    10 N) and settles. Forces and modes as the independent loop's."""
    from hcsynth import design, load_spec
    from hcsynth.analysis.safety import safety
    from conftest import EXAMPLES

    d = design(load_spec(EXAMPLES / "hc-p5-lifecycle.yaml"))
    tr = simulate(d)
    n = len(tr.t)
    t = tr.t
    xs = np.interp(t, [0.0, 3.0, 3.02], [0.0, 0.0, 0.01])
    vs = np.where((t >= 3.0) & (t < 3.02), 0.5, 0.0)
    ref = _TextbookLifeCycle(d)
    F = hc_surface_loop(d, xs, vs, -0.005, 0.0, n, ref)
    assert np.max(np.abs(tr.F - F)) < 1e-6
    names = {1: "approach", 2: "contact", 4: "lost"}
    assert [names[int(m)] for m in tr.mode] == ref.modes
    sf = safety(tr, d)
    assert [m["mode"] for m in sf["modes"]] == ["approach", "contact", "lost", "approach", "contact"]
    assert sf["n_losses"] == 1 and 3.0 < sf["modes"][2]["t"] < 3.02 and tr.faults == 0
    before, after = t < 3.0, t >= 3.0
    assert np.max(F[before]) <= 6.0 and abs(F[np.searchsorted(t, 2.9)] - 5.0) < 0.05
    assert np.max(F[after]) <= 6.0 and abs(F[-1] - 5.0) < 0.01
    assert sf["n_recontacts"] == 1 and sf["recontacts"][0]["peak_n"] <= 6.0
    plain = simulate(design(load_spec(EXAMPLES / "motion" / "paper-retreat.yaml")))
    assert np.max(plain.F[plain.t >= 3.0]) > 10.0  # the chase the life cycle avoids
