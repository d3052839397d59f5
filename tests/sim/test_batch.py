"""hcsynth/sim/batch.py: many closed loops at once, each equal to its own scalar loop."""

import numpy as np
import pytest

from hcsynth import metrics
from hcsynth.physics.equilibrium import equilibria
from hcsynth.physics.laws import Contact
from hcsynth.sim.batch import simulate_batch, table2_tissues
from hcsynth.sim.simulate import simulate

from conftest import make_design


@pytest.mark.parametrize("limits", [None, {"u_max": 0.2, "force_max": 4.0}])
def test_batch_equals_the_reference_loop_tissue_by_tissue(limits):
    over = {} if limits is None else {"limits": limits}
    d = make_design(**over)
    P = table2_tissues(6, seed=5)
    res = simulate_batch(d, "hunt_crossley", P, duration=1.5, keep=range(6))
    for i in range(6):
        tr = simulate(d, tissue=Contact("hunt_crossley", {k: float(P[k][i]) for k in P}), duration=1.5)
        assert np.max(np.abs(res.kept[i]["F"] - tr.F)) < 1e-9
        assert np.max(np.abs(res.kept[i]["u"] - tr.u)) < 1e-9
        assert int(res.faults[i]) == tr.faults
        for key, val in metrics(tr, d.spec.simulation.reference).items():
            if val is None:
                assert np.isnan(res.metrics[key][i])
            else:
                assert res.metrics[key][i] == pytest.approx(val, rel=1e-9, abs=1e-12)
    if limits:
        assert np.all(res.faults & 4)  # saturated: the small u_max binds on the 5 N step


def test_batch_equilibrium_equals_the_closed_form():
    P = table2_tissues(100, seed=1)
    x = equilibria("hunt_crossley", P, 0.5)
    assert np.allclose(x, (0.5 / P["K"]) ** (1 / P["beta"]), rtol=1e-12)


def test_batch_of_robots_sensors_and_lag_tissues_equals_the_reference_loop_by_loop():
    """Per-loop Kelvin-Boltzmann tissues, robot gains, dampings, delays and biases: each loop
    of the batch is the scalar simulation with that loop's truth, bit for bit."""
    from hcsynth.sim.batch import Lanes, run_lanes

    d = make_design("kelvin_boltzmann")
    P = {"K": np.array([600.0, 700.0, 636.05, 500.0]), "eta": np.array([150.0, 120.0, 156.92, 200.0]),
         "gamma": np.array([0.05, 0.03, 0.052, 0.08])}
    lanes = Lanes(model="kelvin_boltzmann", params=P, final=np.array([5.0, 3.0, 8.0, 5.0]),
                  gain=np.array([1.0, 0.7, 1.3, 1.1]), velocity_damping=np.array([0.05, 0.5, 0.0, 2.0]),
                  delay=np.array([0, 1, 3, 2]), bias=np.array([0.0, 0.05, -0.02, 0.1]))
    res = run_lanes(d, lanes, duration=1.5, keep=range(4))
    ref = d.spec.simulation.reference
    for i in range(4):
        r = type(ref)(initial=ref.initial, final=float(lanes.final[i]), step_time=ref.step_time)
        tr = simulate(d, tissue=Contact("kelvin_boltzmann", {k: float(v[i]) for k, v in P.items()}), reference=r,
                      duration=1.5, robot_gain=float(lanes.gain[i]), velocity_damping=float(lanes.velocity_damping[i]),
                      delay_samples=int(lanes.delay[i]), sensor_bias=float(lanes.bias[i]))
        assert np.array_equal(res.kept[i]["F"], tr.F), i
        assert np.array_equal(res.kept[i]["u"], tr.u), i
        m = metrics(tr, r)
        assert res.metrics["mfe_n"][i] == pytest.approx(m["mfe_n"], rel=1e-12)
        assert res.metrics["rise_time_s"][i] == pytest.approx(m["rise_time_s"], rel=1e-12)


def test_batch_with_the_time_varying_gain_equals_the_reference():
    d = make_design(observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying", "P0": 0.5})
    P = table2_tissues(3, seed=7)
    res = simulate_batch(d, "hunt_crossley", P, duration=4.0, keep=range(3))
    for i in range(3):
        tr = simulate(d, tissue=Contact("hunt_crossley", {k: float(P[k][i]) for k in P}), duration=4.0)
        assert np.max(np.abs(res.kept[i]["u"] - tr.u)) < 1e-9


def test_batch_lanes_of_qlv_tissues_equal_the_scalar_loop_bit_for_bit():
    from hcsynth.sim.batch import Lanes, run_lanes

    d = make_design("qlv")
    Pl = {"K": np.array([2000.0, 1500.0, 2500.0]), "eta": np.array([3000.0, 2000.0, 6000.0]),
          "gamma": np.array([0.5, 0.2, 1.5]), "beta": np.array([1.23, 1.5, 1.1])}
    lanes = Lanes(model="qlv", params=Pl, final=np.array([5.0, 3.0, 8.0]), delay=np.array([0, 1, 2]))
    res = run_lanes(d, lanes, duration=1.0, keep=range(3))
    ref = d.spec.simulation.reference
    for i in range(3):
        r = type(ref)(initial=ref.initial, final=float(lanes.final[i]), step_time=ref.step_time)
        tr = simulate(d, tissue=Contact("qlv", {k: float(v[i]) for k, v in Pl.items()}), reference=r,
                      duration=1.0, delay_samples=int(lanes.delay[i]))
        assert np.array_equal(res.kept[i]["F"], tr.F), i
        assert np.array_equal(res.kept[i]["u"], tr.u), i
