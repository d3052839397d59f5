"""hcsynth/physics/surface.py: the surface's position and velocity, and the spec keys that set it."""

import math

import numpy as np
import pytest
import yaml

from hcsynth import spec_from_dict
from hcsynth.errors import SpecError
from hcsynth.physics.surface import Surface, Wave

from conftest import EXAMPLES


def test_sinusoids_add_with_their_analytic_velocity():
    s = Surface(motion=(Wave(0.001, 1.2), Wave(0.0005, 2.4, 0.3)))
    t = np.linspace(0.0, 3.0, 301)
    x, v = s.at(t)
    assert np.allclose(x, 0.001 * np.sin(2 * math.pi * 1.2 * t) + 0.0005 * np.sin(2 * math.pi * 2.4 * t + 0.3),
                       rtol=0, atol=1e-18)
    h = 1e-7  # the velocity is the derivative of the position (central difference)
    assert np.allclose(v, (s.at(t + h)[0] - s.at(t - h)[0]) / (2 * h), rtol=1e-6, atol=1e-9)


def test_a_recorded_trajectory_is_interpolated_linearly_and_held_at_its_ends():
    s = Surface(t=(1.0, 2.0, 2.5), x=(0.0, 0.01, 0.0))
    x, v = s.at(np.array([0.0, 1.0, 1.5, 2.0, 2.25, 2.5, 9.0]))
    assert np.array_equal(x, [0.0, 0.0, 0.005, 0.01, 0.005, 0.0, 0.0])
    assert np.allclose(v, [0.0, 0.01, 0.01, -0.02, -0.02, 0.0, 0.0], rtol=1e-12)  # the later segment at a knot
    both = Surface(motion=(Wave(0.001, 1.0),), t=(0.0, 1.0), x=(0.0, 0.002))
    xb, vb = both.at(np.array([0.25]))
    assert xb[0] == pytest.approx(0.001 + 0.0005) and vb[0] == pytest.approx(0.002, abs=1e-12)


def _spec(**sim):
    data = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())
    data["simulation"].update(sim)
    return spec_from_dict(data, source=str(EXAMPLES / "paper-hc-p5.yaml"))


def test_the_keys_read_and_write_back_and_a_still_surface_keeps_the_hash(tmp_path):
    still = _spec()
    assert not still.simulation.surface.moving and still.simulation.start == "contact"
    assert "surface" not in still.as_mapping()["simulation"] and "gap" not in still.as_mapping()["simulation"]
    csv = tmp_path / "s.csv"
    csv.write_text("t,x\n0,0\n1,0.002\n")
    moving = _spec(surface={"motion": [{"amplitude": 0.001, "frequency": 1.2}], "file": str(csv)}, start="free",
                   gap=0.004)
    assert moving.simulation.surface.t == (0.0, 1.0) and moving.simulation.gap == 0.004
    again = spec_from_dict(moving.as_mapping(), source="x")
    assert again.simulation == moving.simulation
    # the simulation block is analysis: the generated files (their hash) do not change
    assert moving.generation_sha256() == still.generation_sha256()


@pytest.mark.parametrize("sim, field", [
    ({"surface": {"motion": [{"amplitude": 0.001}]}}, "simulation.surface.motion[0].frequency"),
    ({"surface": {"motion": {"amplitude": 0.001, "frequency": 1.0}}}, "simulation.surface.motion"),
    ({"surface": {"motion": [{"amplitude": 0.001, "frequency": -1.0}]}}, "simulation.surface.motion[0].frequency"),
    ({"start": "flying"}, "simulation.start"),
    ({"start": "free", "gap": 0.0}, "simulation.gap"),
    ({"start": "free", "gap": 2.0}, "simulation.gap"),
    ({"tissue": {"model": "qlv", "K": 2000.0, "eta": 3000.0, "gamma": 0.5, "beta": 1.23}, "start": "free"},
     "simulation.start"),
])
def test_bad_surface_and_start_keys_name_their_field(sim, field):
    with pytest.raises(SpecError) as e:
        _spec(**sim)
    assert e.value.field == field, str(e.value)


@pytest.mark.parametrize("text, why", [("t,x\n0,0\n", "at least two"), ("t,x\n0,0\n1,nan\n", "finite"),
                                       ("t,x\n0,0\n1,2,3\n", "two numbers"), ("", "empty")])
def test_a_bad_surface_file_is_refused_with_what_is_wrong(tmp_path, text, why):
    csv = tmp_path / "s.csv"
    csv.write_text(text)
    with pytest.raises(SpecError) as e:
        _spec(surface={"file": str(csv)})
    assert e.value.field == "simulation.surface.file" and why in str(e.value), str(e.value)
