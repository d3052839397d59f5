"""hcsynth/robust/engine.py: the C engine's lanes against the numpy batch and the shipped controller."""

import dataclasses

import numpy as np
import pytest
import yaml

import hcsynth
from hcsynth import load_spec
from hcsynth.robust.chunk import run_chunk
from hcsynth.sim.batch import Lanes, run_lanes, table2_tissues

from conftest import EXAMPLES, CONTACTS


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def _lanes(n=40, seed=3):
    rng = np.random.default_rng(seed)
    return Lanes(model="hunt_crossley", params=table2_tissues(n, seed=seed), final=rng.uniform(2, 20, n),
                 gain=rng.uniform(0.7, 1.3, n), delay=rng.integers(0, 3, n), bias=rng.normal(0, 0.02, n),
                 velocity_damping=rng.uniform(0.0, 0.5, n))


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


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


def test_the_engine_runs_scheduled_controllers_as_the_numpy_batch():
    from hcsynth.robust.chunk import run_chunk

    spec = load_spec(SCHED)
    c = run_chunk(spec, 0, 16, engine="c", linear=False)
    n = run_chunk(spec, 0, 16, engine="numpy", linear=False)
    assert np.allclose(c["mfe_n"], n["mfe_n"], rtol=0, atol=1e-9)
    assert np.array_equal(c["faults"], n["faults"])


def test_robustness_over_qlv_tissues_the_c_engine_equals_the_numpy_batch():
    """The C engine adds the strain input as the batch does (the tissue's pow is the vector
    library's there: equal to 1e-9 N, as for every law)."""
    from hcsynth.robust.chunk import run_chunk
    from hcsynth.spec import spec_from_dict

    from conftest import spec_dict

    spec = spec_from_dict(spec_dict(contact=dict(CONTACTS["qlv"]), design={"poles": [-5.0, -5.0, -0.6667]},
                                    simulation={"tissue": dict(CONTACTS["qlv"]), "duration": 2.0,
                                                "reference": {"initial": 0.5, "final": 5.0, "step_time": 0.5}},
                                    uncertainty={"tissue": {"gamma": {"dist": "uniform", "low": 0.2, "high": 1.0},
                                                            "beta": {"dist": "uniform", "low": 1.1, "high": 1.6}},
                                                 "samples": 24, "seed": 1}), source="<test>")
    c = run_chunk(spec, 0, 24, engine="c", linear=False)
    n = run_chunk(spec, 0, 24, engine="numpy", linear=False)
    for k in ("mfe_n", "std_n", "peak_n", "overshoot_n"):
        assert np.allclose(c[k], n[k], rtol=0, atol=1e-9), k
    assert np.array_equal(c["faults"], n["faults"]) and np.ptp(n["mfe_n"]) > 1e-3  # the lanes differ


def test_lanes_run_in_blocks_with_the_numbers_of_one_block(monkeypatch):
    """The kernel runs a chunk in blocks of BLOCK lanes (the state of a block stays in cache):
    where the block boundaries fall does not change a lane's numbers (blocks of 8 against one
    block of the whole chunk, delays, gain and Kv per lane)."""
    from hcsynth.robust import engine

    d = hcsynth.design(hcsynth.load_spec(ROBUST))
    import dataclasses

    lanes = dataclasses.replace(_lanes(n=37), delay=np.arange(37) % 7)  # up to 6 samples: some lose contact
    whole = (monkeypatch.setattr(engine, "BLOCK", 64), engine.run_lanes_c(d, lanes, 3000))[1]
    small = (monkeypatch.setattr(engine, "BLOCK", 8), engine.run_lanes_c(d, lanes, 3000))[1]
    for k, v in whole.metrics.items():
        assert np.array_equal(v, small.metrics[k], equal_nan=True), k
    for k, v in whole.flags.items():
        assert np.array_equal(v, small.flags[k]), k
    assert np.array_equal(whole.faults, small.faults)
    for k in ("contact_loss", "force_limit", "saturated"):  # both kinds of lane
        assert whole.flags[k].any() and not whole.flags[k].all(), k


@pytest.mark.parametrize("sim", [{"surface": {"motion": [{"amplitude": 0.001, "frequency": 1.2},
                                                         {"amplitude": 0.0005, "frequency": 2.4, "phase": 0.3}]}},
                                 {"start": "free", "gap": 0.004}], ids=["surface", "free-start"])
def test_the_c_engine_runs_a_moving_surface_and_a_free_start_as_the_numpy_batch(sim):
    """Issue 26, item 1: the engine indents each lane relative to the surface of the spec's
    simulation block (positions and velocities at every sample) and starts where the batch does."""
    from hcsynth.robust.engine import run_lanes_c

    d = hcsynth.design(hcsynth.load_spec(ROBUST).replace(simulation=sim))
    lanes = _lanes(n=24)
    a, b = run_lanes_c(d, lanes, 4000), run_lanes(d, lanes, duration=4.0)
    still = run_lanes(hcsynth.design(hcsynth.load_spec(ROBUST)), lanes, duration=4.0)
    assert np.max(np.abs(b.metrics["mfe_n"] - still.metrics["mfe_n"])) > 1e-3  # the case changes the loops
    # on the loops that stay calm and in contact (a loop that rings amplifies the two powers'
    # last-bit difference; an impact too: 1e-7 N here, where the still surface's test holds 1e-9)
    calm = ~a.flags["diverged"] & ~b.flags["diverged"] & (b.metrics["overshoot_n"] < 0.2 * lanes.final) \
        & ~b.flags["contact_loss"]
    assert calm.sum() >= 12
    for k in ("mfe_n", "std_n", "peak_n", "final_error_n", "overshoot_n"):
        assert np.max(np.abs(a.metrics[k][calm] - b.metrics[k][calm])) < 1e-7, k
    assert np.array_equal(a.faults[calm], b.faults[calm])
    for k in a.flags:
        assert np.array_equal(a.flags[k][calm], b.flags[k][calm]), k


def _drift_spec(samples=24):
    data = yaml.safe_load((EXAMPLES / "motion" / "heartbeat-model.yaml").read_text())
    data["simulation"]["duration"] = 4.0
    data["uncertainty"] = {"samples": samples, "seed": 3, "surface": {
        "frequency_scale": {"dist": "uniform", "low": 0.8, "high": 1.2},
        "amplitude_scale": {"dist": "uniform", "low": 0.5, "high": 1.5}}}
    return hcsynth.spec_from_dict(data, source=str(EXAMPLES / "motion" / "heartbeat-model.yaml"))


def test_drawn_surface_rates_run_on_both_engines_and_as_the_single_loop():
    """Issue 26, item 4: uncertainty.surface scales every sinusoid's frequency (a heart rate away
    from the modelled one) and amplitude per sample; the C engine equals the numpy batch, and a
    sample's hold error is the single loop's on its own surface."""
    from hcsynth.robust.report import worst_spec
    from hcsynth.robust.summary import summarize

    spec = _drift_spec()
    c = run_chunk(spec, 0, 24, engine="c", linear=False)
    n = run_chunk(spec, 0, 24, engine="numpy", linear=False)
    assert np.ptp(c["surface_frequency_scale"]) > 0.2 and np.ptp(c["hold_rms_error_n"]) > 0.05
    for k in ("hold_rms_error_n", "hold_max_error_n", "mfe_n", "peak_n"):
        assert np.max(np.abs(c[k] - n[k])) < 1e-9, k
    s = summarize(spec, c, "c", 0, 0.0, worst_by="failure", analysis="simulation")
    assert s["metrics"]["hold_rms_error_n"]["max"] == pytest.approx(np.max(c["hold_rms_error_n"]))
    one = hcsynth.spec_from_dict(worst_spec(spec, s), source=spec.source)
    tr = hcsynth.simulate(hcsynth.design(one))
    i = s["worst"]["index"]
    assert hcsynth.metrics(tr, one.simulation.reference)["hold_rms_error_n"] == pytest.approx(
        c["hold_rms_error_n"][i], rel=1e-9)


@pytest.mark.parametrize("example", ["paper-kb-p5", "qlv-p5"])
def test_the_c_engine_runs_a_lag_law_on_a_moving_surface_as_the_numpy_batch(example):
    """The lag laws' force state follows the indentation (Kelvin-Boltzmann: the surface's share
    of its state; qlv: the strain at the indentation) in the engine as in the batch."""
    from hcsynth.robust.engine import run_lanes_c

    spec = load_spec(EXAMPLES / f"{example}.yaml")
    moving = spec.replace(simulation={"duration": 3.0, "surface": {"motion": [{"amplitude": 0.0005, "frequency": 1.2}]}})
    d = hcsynth.design(moving)
    t = moving.simulation.tissue
    n = 16
    lanes = Lanes(model=t.model, params={k: v * np.linspace(0.8, 1.2, n) for k, v in t.params.items()},
                  final=np.linspace(3.0, 8.0, n), gain=np.linspace(0.9, 1.1, n))
    a, b = run_lanes_c(d, lanes, 3000), run_lanes(d, lanes)
    still = run_lanes(hcsynth.design(spec.replace(simulation={"duration": 3.0})), lanes)
    assert np.min(np.abs(b.metrics["hold_rms_error_n"] - still.metrics["hold_rms_error_n"])) > 1e-4
    for k in ("mfe_n", "std_n", "peak_n", "hold_rms_error_n", "hold_max_error_n"):
        assert np.max(np.abs(a.metrics[k] - b.metrics[k])) < 1e-9, k
    assert np.array_equal(a.faults, b.faults)


@pytest.mark.parametrize("surface", [False, True], ids=["approach", "retreat"])
def test_the_c_engine_runs_the_life_cycle_as_the_numpy_batch(surface):
    """Issue 26, item 3 in the engine: the modes, the approach drive, the engage and the loss printed
    lane-wise from the same model; each lane's metrics as the batch's (lanes without a delay: a
    delayed impact amplifies the two pows' last-bit difference, with or without a life cycle)."""
    from hcsynth.robust.engine import run_lanes_c

    spec = load_spec(EXAMPLES / "hc-p5-lifecycle.yaml")
    if not surface:
        spec = spec.replace(simulation={"surface": {"motion": []}})
    d = hcsynth.design(spec)
    lanes = dataclasses.replace(_lanes(n=24), delay=np.zeros(24, dtype=int))
    a, b = run_lanes_c(d, lanes, 6000), run_lanes(d, lanes)
    assert np.all(b.flags["contact_loss"]) == surface  # the retreat loses every lane's contact once
    for k in ("mfe_n", "std_n", "peak_n", "final_error_n", "overshoot_n", "hold_rms_error_n"):
        assert np.nanmax(np.abs(a.metrics[k] - b.metrics[k])) < 1e-9, k
    assert np.array_equal(a.faults, b.faults)
    for k in a.flags:
        assert np.array_equal(a.flags[k], b.flags[k]), k
