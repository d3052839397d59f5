"""Every number hcsynth prints is checked against the closed loop (issue 21).

The oracle here is independent of hcsynth's margins module: the controller is read off the
lowered program by running the Python reference on unit inputs (state, last command, y, r),
and the sampled closed loop with its delay buffer is assembled here, in another state order,
from that read-off and the ZOH plant. Its eigenvalues are the judge of every margin; its
frequency response is evaluated by a plain solve at each point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
import yaml

from hcsynth import design, lower, parse_spec
from hcsynth.backends.python import PythonController
from hcsynth.errors import HcsynthError

X149 = """
name: x149
sample_time: 0.0012185
robot: {velocity_damping: 0.100287, delay_samples: 4}
contact: {model: qlv, K: 6096.33, eta: 59045.1, gamma: 2.05487, beta: 2.43341}
operating_point: {force: 1.3335}
design: {poles: [-2.25887, -15.6507, -80.0635]}
observer: {Qx: 4.441e-06, Qp: 0.002062, R: 0.06231}
simulation: {delay_samples: 4}
"""


class Oracle:
    """The lowered controller (double) read off the Python reference, closed around a plant."""

    @classmethod
    def frozen(cls, d, force: float, plant) -> "Oracle":
        """A scheduled controller frozen at ``force``: its program read off at that force
        (hcsynth.analysis.schedule.frozen_compensator, the same [xa; u] state), on ``plant``."""
        from hcsynth.analysis.schedule import frozen_compensator

        M, K, _ = frozen_compensator(d, force)
        self = cls.__new__(cls)
        self.A, self.By, self.Br = np.asarray(M), np.asarray(K)[:, 0], None
        self.Phi, self.Gamma, self.C = np.asarray(plant.Phi), np.asarray(plant.Gamma)[:, 0], np.asarray(plant.C)[0]
        self.ts = d.sample_time
        return self

    def __init__(self, d, plant=None):
        model = lower(d, "double")
        ctrl = PythonController(model)
        ctrl.init(0.0)
        prog = model.program
        names = list(prog.state) + list(prog.ref_state)
        S = len(names)
        cols = []
        for j in range(S + 3):  # columns: each state, u (last command), y, r
            ctrl.state = {k: float(i == j) for i, k in enumerate(names)}
            ctrl.u = float(j == S)
            ctrl.faults = 0
            u = ctrl.step(float(j == S + 1), float(j == S + 2))
            cols.append([float(ctrl.state[k]) for k in names] + [float(u)])
        T = np.array(cols).T  # (S + 1, S + 3)
        self.A, self.By, self.Br = T[:, :S + 1], T[:, S + 1], T[:, S + 2]
        p = plant or d.undelayed
        self.Phi, self.Gamma, self.C = np.asarray(p.Phi), np.asarray(p.Gamma)[:, 0], np.asarray(p.C)[0]
        self.ts = d.sample_time

    def closed(self, k: float = 1.0, delay: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(A, B_r) of the loop on X(k) = [z(k-1); u(k-1) .. u(k-d); x(k)], r the input."""
        n, m = len(self.Phi), len(self.A)
        S = m + delay + n
        A = np.zeros((S, S))
        B = np.zeros(S)
        zr, xr = slice(0, m), slice(m + delay, S)  # the buffer's rows are m .. m + delay - 1
        # z(k) = A z(k-1) + By C x(k) + Br r
        A[zr, zr] = self.A
        A[zr, xr] = np.outer(self.By, self.C)
        B[zr] = 0.0 if self.Br is None else self.Br
        u_row_A = np.zeros(S)  # u(k) as a row over X(k)
        u_row_A[zr] = self.A[-1]
        u_row_A[xr] = self.By[-1] * self.C
        u_r = 0.0 if self.Br is None else self.Br[-1]
        if delay == 0:
            A[xr, :] = k * np.outer(self.Gamma, u_row_A)
            A[xr, xr] += self.Phi
            B[xr] = k * self.Gamma * u_r
        else:
            A[m, :] = u_row_A  # the newest buffer slot holds u(k)
            B[m] = u_r
            for i in range(1, delay):
                A[m + i, m + i - 1] = 1.0
            A[xr, xr] = self.Phi
            A[xr, m + delay - 1] = k * self.Gamma  # the oldest command u(k-d) drives the plant
        return A, B

    def radius(self, k: float = 1.0, delay: int = 0) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.closed(k, delay)[0]))))

    def radii(self, ks, delay: int = 0) -> np.ndarray:
        A0, A1 = self.closed(0.0, delay)[0], self.closed(1.0, delay)[0]  # the loop is affine in k
        ks = np.asarray(ks, dtype=float)
        mats = A0[None] + ks[:, None, None] * (A1 - A0)[None]
        return np.max(np.abs(np.linalg.eigvals(mats)), axis=1)

    def loop(self, w, delay: int = 0) -> np.ndarray:
        """L(e^{j w Ts}) = -z^-d U/Y G(z) (r = 0), by a solve at each point."""
        m, n = len(self.A), len(self.Phi)
        z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)) * self.ts)[:, None, None]
        Dz = -np.linalg.solve(np.eye(m) - self.A / z, np.broadcast_to(self.By[:, None], (len(z), m, 1)))[:, -1, 0]
        Gz = (self.C @ np.linalg.solve(z * np.eye(n) - self.Phi,
                                       np.broadcast_to(self.Gamma[:, None], (len(z), n, 1))))[:, 0]
        return Dz * Gz * z[:, 0, 0] ** (-delay)

    def static_gain(self, delay: int = 0) -> float:
        A, B = self.closed(1.0, delay)
        x = np.linalg.solve(np.eye(len(A)) - A, B)
        return float(self.C @ x[-len(self.Phi):])


def gain_edges(orc: Oracle, delay: int) -> tuple[float, float]:
    """The interval of stable loop gains around 1, by eigenvalues alone (1 % steps over six
    decades, then bisection)."""
    out = []
    for sign in (1, -1):
        ks = 1.02 ** (sign * np.arange(1, 700))
        r = orc.radii(ks, delay)
        bad = np.nonzero(r >= 1.0)[0]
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


def test_lr_of_an_ill_conditioned_design_is_the_exact_one_and_the_loop_tracks():
    """Issue 21's x149: cond(I - Phi + Gamma L) = 3.4e11; CasADi's default solve gave 0.0786."""
    d = design(parse_spec(X149, source="<x149>"))
    dp, und = d.discrete, d.undelayed
    # closed form Lr = Delta(1) / N(1): the placed characteristic polynomial (delta form: the
    # eigenvalues of Phi - I - Gamma L are z - 1) over the plant numerator at z = 1 (Rosenbrock)
    delta1 = float(np.real(np.prod(-np.linalg.eigvals(dp.Phi_minus_I - dp.Gamma @ d.L))))
    N1 = float(np.linalg.det(np.block([[-und.Phi_minus_I, und.Gamma], [-und.C, np.zeros((1, 1))]])))
    assert d.Lr == pytest.approx(delta1 / N1, rel=1e-6)
    assert d.Lr == pytest.approx(52.936290572832918, rel=1e-12)  # 50-digit arithmetic (mpmath) on the same matrices
    assert Oracle(d, dp).static_gain() == pytest.approx(1.0, rel=1e-7)


def test_a_design_whose_static_gain_is_not_one_is_refused(monkeypatch):
    import hcsynth.control.design as dm

    monkeypatch.setattr(dm, "reference_gain", lambda *a: 0.0786)
    with pytest.raises(HcsynthError, match="static gain from r to F is .* not 1"):
        design(parse_spec(X149, source="<x149>"))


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


@pytest.mark.parametrize("target", ["c", "eigen"])
def test_the_compiled_state_is_sized_by_the_generated_code(tmp_path, target):
    """A time-varying design with 30 samples of delay has a state over 4096 bytes (the harness's
    old fixed buffer: heap corruption); the generated code exports its size and the harness
    allocates exactly that, and the compiled step equals the Python reference."""
    from conftest import make_spec
    from hcsynth.backends.build import CompiledController, build_shared

    spec = make_spec(robot={"velocity_damping": 0.05, "delay_samples": 30},
                     observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying", "P0": 1.0})
    model = lower(design(spec), "double")
    # -O0: the large straight-line step compiles in a fraction of -O2's time; the sizes are the same
    ctl = CompiledController(build_shared(model, target, str(tmp_path), flags=("-O0",)), model)
    S = 2 + 30 + 1  # augmented states
    assert ctl.state_size >= 8 * (S + S * (S + 1) // 2 + S + 1) > 4096
    ref = PythonController(model)
    for c in (ctl, ref):
        c.init(0.5)
    for k in range(300):
        y = 0.5 + 0.01 * math.sin(0.1 * k)
        assert ctl.step(y, 5.0) == ref.step(y, 5.0)


def test_the_python_control_cross_check_in_docs_api_gives_hcsynths_margins():
    """docs/api.md's first example, run: python-control on a dense grid agrees with hcsynth's PM and
    modulus margin; control.margin, which the docs warn against, does not."""
    import re

    import control

    from conftest import ROOT

    code = re.search(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S).group(1)
    env: dict = {}
    exec(compile(code, "docs/api.md", "exec"), env)  # the repository's own documentation example
    d = env["d"]
    assert float(env["pm"]) == pytest.approx(d.margins.phase_margin_deg, abs=0.01)
    assert float(env["wgc"]) == pytest.approx(d.margins.gain_crossover_rad_s, rel=1e-4)
    assert float(env["sm"]) == pytest.approx(d.margins.modulus_margin, abs=1e-4)
    assert float(env["gm"]) == pytest.approx(d.margins.gain_interval[0], rel=1e-3)
    _, pm_wrong, _, _ = control.margin(env["sys"].loop)
    assert abs(pm_wrong - d.margins.phase_margin_deg) > 30  # "PM 8.5 deg at 10 rad/s"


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


def test_simulate_fails_on_instability_by_default(tmp_path):
    """Issue 21: simulate exited 0 on a flagged instability unless --fail-on was given."""
    from conftest import EXAMPLES, run_cli

    data = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())
    data["simulation"]["delay_samples"] = 20
    p = tmp_path / "d20.yaml"
    p.write_text(yaml.safe_dump(data))
    code, out, err = run_cli("simulate", p)
    assert code == 1 and "--fail-on unstable" in err and "FLAGGED:" in out
    code, out, err = run_cli("simulate", p, "--fail-on", "none")
    assert code == 0
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml")
    assert code == 0 and "static error" in out


def test_a_loop_unstable_at_its_simulation_delay_is_called_unstable(tmp_path):
    """Issue 28 item 1: the paper's design with simulation.delay_samples 20 has gain interval
    [0, 0] and peaks at 8.8e4 N, yet design warned 'PM 143.19 deg, GM 4.14 dB' and compare
    printed them. The verdict comes from the eigenvalues."""
    import json

    from conftest import EXAMPLES, run_cli

    data = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())
    for delay in (20, 30, 50):
        data["simulation"]["delay_samples"] = delay
        p = tmp_path / f"d{delay}.yaml"
        p.write_text(yaml.safe_dump(data))
        code, out, err = run_cli("design", p)
        assert code == 0 and f"true delay of {delay} samples the loop is unstable" in err
        assert "UNSTABLE" in out
        code, out, err = run_cli("design", p, "--json")
        tl = json.loads(out)["true_loop_margins"]
        assert tl["stable"] is False and tl["spectral_radius"] > 1 and tl["phase_margin_deg"] is None
        orc = Oracle(design(parse_spec(p.read_text(), source=str(p))))
        assert orc.radius(1.0, delay) == pytest.approx(tl["spectral_radius"], rel=1e-6)
    code, out, err = run_cli("compare", p, "--json")
    row = json.loads(out)["rows"][0]
    assert row["linear_stable"] is False and row["phase_margin_deg"] is None


@pytest.mark.parametrize("example", ["qlv-p5", "paper-kb-p5", "paper-hc-p5"])
def test_only_true_phase_crossovers_are_listed(example):
    """Issue 21 item 4: design --json listed 218 phase crossovers between 1e-4 and 1.5e-4 rad/s
    for qlv-p5 (rounding flipping a type-2 loop's phase around -180 deg). Each listed one is a
    real crossing of the negative real axis: L there is real and negative (the oracle's own
    response), and Im L changes sign across it."""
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


def test_verify_compares_the_active_states_as_its_docstring_says():
    """Issue 22 item 6: verify's docstring said it compared active states; it compared commands and
    faults only. A compiled run whose active state differs is now a failed comparison."""
    from hcsynth.verify import _against_reference

    u, p, f = np.array([1.0, 2.0]), np.array([0.5, 0.25]), np.array([0, 0])
    assert _against_reference("x", "c", "double", (u, p, f), (u, p, f), 0.0).ok
    bad = _against_reference("x", "c", "double", (u, p, f), (u, p * (1 + 1e-9), f), 0.0)
    assert not bad.ok and bad.active_state_rel_diff == pytest.approx(1e-9, rel=1e-3)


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


def test_design_prints_the_disk_margin_and_its_skew_on_request():
    import json

    from conftest import EXAMPLES, run_cli

    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--json", "--disk-skew", "1")
    m = json.loads(out)["margins"]
    assert code == 0 and m["disk"]["sigma"] == 1.0 and m["disk"]["alpha"] == pytest.approx(m["modulus_margin"], rel=1e-9)
    assert set(m["disk"]) == {"alpha", "sigma", "gain", "phase_deg", "rad_s"}
    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml")
    assert "disk margin alpha = " in out and "(skew 0)" in out
    code, _, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--disk-skew", "1.5")
    assert code == 2 and "--disk-skew" in err
