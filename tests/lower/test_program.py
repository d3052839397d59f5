"""hcsynth/lower/program.py and numeric.py: the straight-line program every backend prints."""

import numpy as np
import pytest
import yaml

import hcsynth
from hcsynth import design, load_spec, lower
from hcsynth.backends.python import PythonController
from hcsynth.lower.program import program

from conftest import make_design, reference, EXAMPLES
from helpers import one_line_exit_2, spec_file


class MatrixAOB:
    """docs/method.md written with matrices: the oracle of the straight-line program."""

    def __init__(self, d, time_varying=False):
        self.d = d
        self.tv = time_varying

    def init(self, y0):
        m = self.d.order + 1
        self.xa = np.zeros((m, 1))
        self.xa[0, 0] = y0
        self.u = 0.0
        self.P = self.d.spec.observer.P0 * np.eye(m)

    def step(self, y, r):
        d = self.d
        xp = d.Phi_a @ self.xa + d.Gamma_a * self.u
        if self.tv:
            P1 = d.Phi_a @ self.P @ d.Phi_a.T + d.Q
            K = P1 @ d.C_a.T / (float((d.C_a @ P1 @ d.C_a.T)[0, 0]) + d.R)
            self.P = P1 - K @ d.C_a @ P1
        else:
            K = d.kalman_gain
        self.xa = xp + K * (y - float((d.C_a @ xp)[0, 0]))
        self.u = d.Lr * r - float((d.L_aug @ self.xa)[0, 0])
        return self.u


PAPER = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


def _filtered(path, **changes):
    return load_spec(path).replace(reference_filter="plant_zero", **changes)


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann", "elastic"])
@pytest.mark.parametrize("gain", ["steady_state", "time_varying"])
def test_program_equals_the_matrix_form(model, gain):
    obs = {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": gain}
    if gain == "time_varying":
        obs["P0"] = 0.5
    d = make_design(model, observer=obs)
    ref, oracle = reference(d), MatrixAOB(d, gain == "time_varying")
    rng = np.random.default_rng(1)
    ref.init(0.5)
    oracle.init(0.5)
    for k in range(3000):
        y = 0.5 + 4.5 * (k > 200) + 0.05 * rng.standard_normal()
        r = 0.5 + 4.5 * (k > 100)
        a, b = ref.step(y, r), oracle.step(y, r)
        assert a == pytest.approx(b, rel=1e-10, abs=1e-12)


def test_zero_and_unit_terms_are_folded_away():
    ss = program(make_design("hunt_crossley"))
    tv = program(make_design("hunt_crossley", observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005,
                                                        "gain": "time_varying"}))
    for prog in (ss, tv):
        for a in prog.assigns:
            for t in a.terms:
                assert t.coef != 0.0
    # HC: Phi = [[e^-KvTs, .], [0, 1]]: the predicted second state is xa1 + Gamma1 w, one multiply
    xp1 = next(a for a in tv.assigns if a.target == "xp1")
    assert [(t.coef, t.a) for t in xp1.terms][0] == (1.0, "xa1") and len(xp1.terms) == 2
    # the steady-state step: per state one sum over (xa, u, y) plus the base, and one for u
    ops = ss.operation_count()
    n, m = 2, 3
    dense = (m * (m + 1) + m + m + 1) * 2  # dense predict, correct, control: multiplies and adds
    assert ops["mul"] + ops["add"] < dense
    # at most: per state n + 2 products and their adds plus the base; the command n + 3 products
    assert ops["mul"] <= m * (n + 2) + (n + 3) and ops["div"] == 0
    assert ops["add"] <= 2 + m * (n + 2) + (n + 3)  # w = p + u and e0 = y - xa0 once each


def test_sums_are_balanced_trees():
    from hcsynth.lower.program import Term, tree

    t = tuple(Term(float(i + 1), f"v{i}") for i in range(5))
    assert tree(t) == (((t[0], t[1]), t[2]), (t[3], t[4]))
    assert tree(t[:1]) == t[0]


def test_float_reference_is_single_precision_and_close_to_double():
    """In the closed loop (the observer's integrators make an open-loop replay drift)."""
    from hcsynth import simulate

    d = make_design()
    c32 = reference(d, "float")
    c32.init(0.5)
    assert isinstance(c32.step(0.5, 5.0), np.float32)
    a, b = simulate(d, precision="double"), simulate(d, precision="float")
    assert np.max(np.abs(a.u - b.u)) < 1e-4 * np.max(np.abs(a.u))
    assert np.max(np.abs(a.F - b.F)) < 1e-4


@pytest.mark.parametrize("model,precision", [("hunt_crossley", "double"), ("kelvin_boltzmann", "float")])
def test_freezing_the_gain_at_the_fixed_point_changes_no_number(model, precision):
    """eq. 35 reaches an exact fixed point; skipping it from then on gives the same commands."""
    obs = {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying", "P0": 1.0}
    d = make_design(model, observer=obs)
    frozen, always = reference(d, precision), reference(d, precision)
    frozen.init(0.5)
    always.init(0.5)
    rng = np.random.default_rng(4)
    for k in range(8000):
        y, r = 0.5 + 4.5 * (k > 300) + 0.01 * rng.standard_normal(), 0.5 + 4.5 * (k > 250)
        always.gain_frozen = False  # recompute eq. 35 every sample
        assert frozen.step(y, r) == always.step(y, r)
    assert frozen.gain_frozen
    assert frozen.P == always.P and frozen.K == always.K


def test_float_lowering_keeps_the_specs_hash():
    """The precision belongs to the lowered controller: a float controller of a double spec
    carries the spec's own SHA-256 (firmware and benchmarks go this way too)."""
    d = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    for precision in ("double", "float"):
        model = hcsynth.lower(d, precision)
        assert model.spec_sha256 == d.spec.generation_sha256()
        h = hcsynth.backends.render(model, "c")["paper_hc_p5.h"]
        assert f'PAPER_HC_P5_SPEC_SHA256 "{d.spec.generation_sha256()}"' in h
        assert f"typedef {precision} paper_hc_p5_real;" in h


@pytest.mark.parametrize("u_max,why", [(1e39, "overflows float"), (1e-320, "underflows float")])
def test_a_float_controller_refuses_constants_it_cannot_hold(u_max, why, tmp_path):
    data = {**PAPER, "limits": {"u_max": u_max, "force_max": 15.0}}
    err = one_line_exit_2(["generate", spec_file(tmp_path, data), "-o", tmp_path / "g", "--precision", "float"],
                          "limits.u_max")
    assert why in err and not (tmp_path / "g").exists()


@pytest.mark.parametrize("example,within", [("qlv-p5", 30000), ("hc-p5-scheduled", 8000)])
def test_a_float_filter_reaches_a_held_reference_exactly(example, within):
    """The filter's state is its lag behind r: on a held reference the lag decays with full
    relative precision and rf becomes r exactly. The textbook form rf + c (r - rf) in float
    stalls where c (r - rf) is under half an ulp of rf: 0.4 to 1.4 mN short of 20 N here."""
    spec = _filtered(EXAMPLES / f"{example}.yaml", precision="float")
    if example == "qlv-p5":  # its third pole sits on the zero (refused with the filter): move it
        spec = spec.replace(poles=(-5.0, -5.0, -25.0))
    d = design(spec)
    ctl = PythonController(lower(d, "float"))
    ctl.init(0.0)
    for k in range(within):
        ctl.step(20.0, 20.0)
        if ctl.filtered_reference == np.float32(20.0):
            break
    assert ctl.filtered_reference == np.float32(20.0) and k < within - 1
    c = np.float32((d.schedule[-1] if d.scheduled else d).reference_filter[0])
    rf = np.float32(0.0)
    for _ in range(10 * within):
        rf = rf + c * (np.float32(20.0) - rf)
    assert 3e-4 < 20.0 - float(rf) < 2e-3
