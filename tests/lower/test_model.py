"""hcsynth/lower/model.py: the controller model's safety rules, as the reference evaluates them."""

import math
import numpy as np
import pytest

from hcsynth import design, load_spec, lower
from hcsynth.backends.python import PythonController
from hcsynth.lower.model import FAULT

from conftest import make_design, reference, EXAMPLES


FAULT_NONFINITE_INPUT, FAULT_FORCE_LIMIT = FAULT["NONFINITE_INPUT"], FAULT["FORCE_LIMIT"]


FAULT_SATURATED, FAULT_NUMERIC = FAULT["SATURATED"], FAULT["NUMERIC"]


class _Glitchy:
    """The controller behind a force sensor that reads ``value`` once, at sample ``at``."""

    def __init__(self, ctrl, at: int, value: float):
        self.ctrl, self.at, self.value, self.k = ctrl, at, value, 0

    def init(self, y0):
        self.ctrl.init(y0)

    def step(self, y, r):
        self.k += 1
        return self.ctrl.step(self.value if self.k == self.at + 1 else y, r)

    @property
    def active_state(self):
        return self.ctrl.active_state

    @property
    def faults(self):
        return self.ctrl.faults


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


def _filtered(path, **changes):
    return load_spec(path).replace(reference_filter="plant_zero", **changes)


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


def test_force_valid_max_keeps_one_sensor_glitch_out_of_the_state():
    """Issue 15 item 12: one 1 ms sample of y = 1e6 N. Without the bound it enters the state;
    with limits.force_valid_max it is ignored (the last command stands) and flagged."""
    from hcsynth import design, load_spec, lower, simulate
    from hcsynth.backends.python import PythonController
    from hcsynth.lower.model import FAULT

    guarded = design(load_spec(EXAMPLES / "hc-p5-glitch-guard.yaml"))
    plain = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    at = 3000  # mid-run, at 3 s, in steady contact
    clean = simulate(guarded)
    hit = simulate(guarded, controller=_Glitchy(PythonController(lower(guarded)), at, 1e6))
    assert hit.faults & FAULT["IMPLAUSIBLE_INPUT"] and not clean.faults & FAULT["IMPLAUSIBLE_INPUT"]
    assert hit.u[at] == hit.u[at - 1]  # the glitch sample returns the last command
    assert np.max(np.abs(hit.F - clean.F)) < 1e-3  # one held sample: the force barely moves
    assert abs(hit.F[-1] - 5.0) < 0.01
    bare = simulate(plain, controller=_Glitchy(PythonController(lower(plain)), at, 1e6))
    assert not bare.faults & FAULT["IMPLAUSIBLE_INPUT"]
    assert np.max(np.abs(bare.F - clean.F)) > 100 * np.max(np.abs(hit.F - clean.F))  # what the bound prevents


def test_a_non_finite_reference_leaves_the_filter_where_it_was():
    d = design(_filtered(EXAMPLES / "paper-hc-p5.yaml"))
    ctl = PythonController(lower(d, "double"))
    ctl.init(2.0)
    assert ctl.filtered_reference == 2.0  # the filter starts at the first measured force
    ctl.step(2.0, 5.0)
    before = ctl.filtered_reference
    assert 2.0 < before < 5.0
    for bad in (float("nan"), float("inf")):
        ctl.step(2.0, bad)
        assert ctl.filtered_reference == before and ctl.faults & 1
