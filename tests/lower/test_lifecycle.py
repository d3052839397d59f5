"""The contact life cycle (hcsynth/lower/lifecycle.py): the approach drive against the axis model
discretized by scipy, the engage against the control law's definition, the mode logic on scripted
measurements, the batch against the scalar controller, and the compiled C and Eigen against the
Python reference (both precisions, every kind of design the life cycle takes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

import hcsynth
from hcsynth.backends.python import PythonController
from hcsynth.lower.lifecycle import MODE
from hcsynth.lower.model import FAULT

from conftest import EXAMPLES

LIFE = {"approach_velocity": 0.01, "contact_force": 0.2, "loss_force": 0.05}


def _design(name="paper-hc-p5.yaml", **changes):
    spec = hcsynth.load_spec(EXAMPLES / name)
    return hcsynth.design(spec.replace(lifecycle=changes.pop("lifecycle", LIFE), **changes))


def test_the_approach_drive_brings_the_axis_model_to_the_velocity_with_its_pole():
    """Out of contact the command makes v(k+1) - v_a = exp(-Ts/tau) (v(k) - v_a) for the axis
    xdd = U - Kv xd sampled by scipy's zero-order hold; the controller's velocity estimate is it."""
    d = _design(lifecycle={**LIFE, "approach_time_constant": 0.02})
    ts, kv = d.sample_time, d.spec.velocity_damping
    a, b, *_ = cont2discrete((np.array([[-kv]]), np.array([[1.0]]), np.eye(1), np.zeros((1, 1))), ts, "zoh")
    ctrl = PythonController(hcsynth.lower(d))
    ctrl.init(0.0)
    assert ctrl.mode == MODE["APPROACH"] and ctrl.vh == 0.0
    v, z, va = 0.0, math.exp(-ts / 0.02), 0.01
    for k in range(1000):
        u = ctrl.step(0.0, 5.0)
        v = float(a[0, 0] * v + b[0, 0] * u)
        assert v - va == pytest.approx(z ** (k + 1) * (0.0 - va), rel=1e-9, abs=1e-15)
        assert ctrl.vh == pytest.approx(v, rel=1e-12, abs=1e-18)
    assert ctrl.mode == MODE["APPROACH"] and ctrl.faults == 0
    assert u == pytest.approx(kv * va, rel=1e-6)  # at the velocity: what holds it against Kv


@pytest.mark.parametrize("name, changes", [
    ("paper-hc-p5.yaml", {}),
    ("kb-p2-rest-init.yaml", {}),
    ("hc-p5-time-varying.yaml", {}),
    ("paper-hc-p5.yaml", {"reference_filter": "plant_zero"}),
    ("hc-p5-heartbeat-model.yaml", {}),
])
def test_the_engage_makes_the_law_at_the_measured_force_return_the_command(name, changes):
    """engage(y, u_now): xa0 = y, the plant states as init sets them, the tones zero, the
    reference filter at y, and Lr y - [L 1 ...] xa = u_now (the law's definition, from the
    design's own Lr and L_aug); the mode CONTACT, the velocity estimate 0."""
    d = _design(name, **changes)
    ctrl = PythonController(hcsynth.lower(d))
    ctrl.init(0.0)
    for _ in range(20):
        ctrl.step(0.0, 5.0)
    y, u_now = 0.37, -0.8
    ctrl.engage(y, u_now)
    xa = np.array([ctrl.state[f"xa{i}"] for i in range(d.augmented)])
    assert xa[0] == y
    if d.spec.observer.initial_state == "rest":
        assert np.allclose(xa[1:d.order], np.asarray(d.plant.den[1:d.order], float) * y, rtol=1e-15)
    assert np.all(xa[d.order + 1:] == 0.0)
    assert float(d.Lr * y - d.L_aug[0] @ xa) == pytest.approx(u_now, rel=1e-12, abs=1e-15)
    if d.reference_filter:
        assert ctrl.filtered_reference == y
    assert ctrl.u == u_now and ctrl.mode == MODE["CONTACT"] and ctrl.vh == 0.0 and ctrl.faults == 0
    assert ctrl.entered == MODE["APPROACH"] | MODE["CONTACT"]


def test_an_engage_refuses_bad_inputs_and_clamps_the_command():
    d = _design()
    ctrl = PythonController(hcsynth.lower(d))
    ctrl.init(0.0)
    ctrl.engage(math.nan, 0.0)
    assert ctrl.mode == MODE["APPROACH"] and ctrl.faults == FAULT["NONFINITE_INPUT"]
    ctrl.init(0.0)
    ctrl.engage(1.0, 1e9)  # limits.u_max = 50
    assert ctrl.mode == MODE["CONTACT"] and ctrl.u == 50.0 and ctrl.faults == FAULT["SATURATED"]


def test_the_modes_follow_their_counters_on_standing_samples():
    """3 samples at y >= 0.2 make contact (a dip resets the count; a NaN sample is discarded and
    neither counts nor resets); 5 below 0.05 lose it; LOST lasts one sample."""
    d = _design()
    ctrl = PythonController(hcsynth.lower(d))
    ctrl.init(0.0)
    script = [(0.3, "APPROACH"), (0.3, "APPROACH"), (0.1, "APPROACH"),  # reset by the dip
              (0.2, "APPROACH"), (math.nan, "APPROACH"), (0.25, "APPROACH"), (0.3, "CONTACT"),
              (0.0, "CONTACT"), (0.0, "CONTACT"), (0.0, "CONTACT"), (0.0, "CONTACT"), (0.06, "CONTACT"),  # reset
              (0.0, "CONTACT"), (0.01, "CONTACT"), (math.inf, "CONTACT"), (0.0, "CONTACT"), (0.0, "CONTACT"),
              (0.04, "LOST"), (0.0, "APPROACH"), (0.0, "APPROACH")]
    for k, (y, want) in enumerate(script):
        ctrl.step(y, 5.0)
        assert ctrl.mode == MODE[want], f"sample {k}: y = {y}"
    assert ctrl.entered == MODE["APPROACH"] | MODE["CONTACT"] | MODE["LOST"]
    assert ctrl.faults == FAULT["NONFINITE_INPUT"] | FAULT["FORCE_LIMIT"]  # +Inf is above force_max
    ctrl.init(0.2)  # a first sample at the contact force: the force loop from the start
    assert ctrl.mode == ctrl.entered == MODE["CONTACT"]


def test_out_of_contact_the_estimate_is_frozen_and_a_discarded_sample_returns_the_last_command():
    d = _design("hc-p5-time-varying.yaml")
    ctrl = PythonController(hcsynth.lower(d))
    ctrl.init(0.0)
    frozen, P = dict(ctrl.state), dict(ctrl.P)
    u = [ctrl.step(0.01 * k, 5.0) for k in range(10)]
    assert ctrl.state == frozen and ctrl.P == P  # no windup, no covariance update
    assert ctrl.step(math.nan, 5.0) == u[-1]


def test_a_batch_is_each_of_its_scalar_loops():
    """Lanes in different modes at once: every lane's commands, modes and velocity estimates are
    the scalar controller's, bit for bit."""
    d = _design(reference_filter="plant_zero")
    model = hcsynth.lower(d)
    rng = np.random.default_rng(4)
    lanes, steps = 6, 600
    y = np.clip(np.cumsum(rng.normal(0.0, 0.05, (steps, lanes)), axis=0), 0.0, None)
    y[rng.random((steps, lanes)) < 0.01] = np.nan
    batch = PythonController(model, batch=lanes)
    batch.init(np.array([0.0, 0.3, 0.0, 0.19, 0.2, 1.0]))
    out = np.array([[*batch.step(y[k], np.full(lanes, 5.0)), *batch.mode, *batch.vh] for k in range(steps)])
    assert len(set(out[:, lanes:2 * lanes].ravel())) == 3  # every mode met
    for lane, y0 in enumerate((0.0, 0.3, 0.0, 0.19, 0.2, 1.0)):
        one = PythonController(model)
        one.init(y0)
        got = np.array([[one.step(y[k, lane], 5.0), one.mode, one.vh] for k in range(steps)])
        assert np.array_equal(got, out[:, [lane, lanes + lane, 2 * lanes + lane]])


@pytest.mark.parametrize("name, changes, precision", [
    ("hc-p5-lifecycle.yaml", {}, "double"),
    ("hc-p5-lifecycle.yaml", {}, "float"),
    ("hc-p5-time-varying.yaml", {}, "float"),
    ("kb-p2-rest-init.yaml", {}, "double"),
    ("hc-p5-glitch-guard.yaml", {"reference_filter": "plant_zero"}, "float"),
    ("hc-p5-heartbeat-model.yaml", {}, "double"),
])
def test_verify_is_bit_exact_with_the_life_cycle(name, changes, precision):
    """C and Eigen: commands, active states, faults and modes equal the reference's on the closed
    loop and on the fault replay (with hand-overs and losses); the example in both precisions,
    the other kinds of design in one each."""
    spec = hcsynth.load_spec(EXAMPLES / name)
    d = hcsynth.design(spec if spec.lifecycle else spec.replace(lifecycle=LIFE, **changes))
    for c in hcsynth.verify(d, targets=("c", "eigen"), precision=precision):
        assert c.ok and c.max_abs_diff == 0.0 and c.modes_equal and c.faults_equal, c
