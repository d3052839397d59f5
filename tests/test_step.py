"""The reference step (straight-line program) against the matrix form of docs/method.md."""

import math

import numpy as np
import pytest

from hcsynth.lower.model import FAULT
from hcsynth.lower.program import program

FAULT_NONFINITE_INPUT, FAULT_FORCE_LIMIT = FAULT["NONFINITE_INPUT"], FAULT["FORCE_LIMIT"]
FAULT_SATURATED, FAULT_NUMERIC = FAULT["SATURATED"], FAULT["NUMERIC"]

from conftest import make_design, reference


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


def test_non_finite_input_never_reaches_the_state():
    d = make_design()
    c = reference(d)
    c.init(0.5)
    u1 = c.step(0.6, 5.0)
    before = dict(c.state)
    for bad in (math.nan, math.inf, -math.inf):
        assert c.step(bad, 5.0) == u1
        assert c.step(0.6, bad) == u1
    assert c.state == before
    assert c.faults == FAULT_NONFINITE_INPUT


def test_saturation_and_no_windup_of_the_active_state():
    lim = {"u_max": 0.05}
    d = make_design(limits=lim)
    free = make_design()
    c, f = reference(d), reference(free)
    c.init(0.5)
    f.init(0.5)
    for _ in range(2000):  # blocked: the force never follows (e.g. the tool against a stop)
        u = c.step(0.5, 5.0)
        f.step(0.5, 5.0)
        assert abs(u) <= 0.05
    assert c.faults & FAULT_SATURATED
    # the observer predicted with the applied command: its estimate of the command's effect
    # stays bounded, while the unsaturated one keeps integrating
    assert abs(c.active_state) < abs(f.active_state)


def test_force_limit_sets_its_bit_and_the_step_still_runs():
    d = make_design(limits={"force_max": 15.0})
    c = reference(d)
    c.init(0.5)
    c.step(14.9, 5.0)
    assert c.faults == 0
    c.step(15.1, 5.0)
    assert c.faults == FAULT_FORCE_LIMIT


def test_overflow_is_discarded():
    d = make_design()
    c = reference(d)
    c.init(0.5)
    c.step(0.5, 0.5)
    before = dict(c.state)
    u = c.step(1e308, 1e308)
    assert math.isfinite(u)
    assert c.faults & FAULT_NUMERIC
    assert c.state == before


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


def test_force_limit_does_not_depend_on_the_order_of_the_checks():
    """y finite and above force_max sets FORCE_LIMIT even when r is not finite (fuzzing found
    the opposite: seed 2, step 855002); +Inf is above the limit, NaN is not."""
    d = make_design(limits={"u_max": 50.0, "force_max": 10.0})
    for y, r, want in ((12.0, float("nan"), FAULT_FORCE_LIMIT | FAULT_NONFINITE_INPUT),
                       (12.0, float("inf"), FAULT_FORCE_LIMIT | FAULT_NONFINITE_INPUT),
                       (float("inf"), 5.0, FAULT_FORCE_LIMIT | FAULT_NONFINITE_INPUT),
                       (float("nan"), 5.0, FAULT_NONFINITE_INPUT), (1.5e308, 5.0, FAULT_FORCE_LIMIT | FAULT_NUMERIC)):
        c = reference(d)
        c.init(0.5)
        c.step(y, r)
        assert c.faults == want, (y, r)


def test_names_whose_symbols_would_collide_are_refused():
    import hcsynth

    with pytest.raises(hcsynth.SpecError, match="name: found 'x_active'"):
        make_design(name="x_active")


def test_the_safety_rules_are_model_data_every_test_interpreted():
    """The lowered model carries its rules in order, present only with their limits; the Python
    backend has an interpreter for every rule test the model may hold."""
    from hcsynth.backends.python import TESTS
    from hcsynth.lower.model import RULE_TESTS
    from hcsynth.spec import Limits

    assert set(TESTS) == set(RULE_TESTS)
    from hcsynth.lower.model import safety_rules

    full = safety_rules(Limits(u_max=50.0, force_max=30.0, force_valid_max=100.0))
    assert [(r.fault, r.action, r.limit) for r in full] == [
        ("FORCE_LIMIT", "flag", 30.0), ("NONFINITE_INPUT", "discard", None), ("IMPLAUSIBLE_INPUT", "discard", 100.0),
        ("NUMERIC", "discard", None), ("SATURATED", "clamp", 50.0)]
    assert [r.fault for r in safety_rules(Limits())] == ["NONFINITE_INPUT", "NUMERIC"]
