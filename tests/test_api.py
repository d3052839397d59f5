"""The public Python API: specs from dicts, validated replacement, python-control objects,
the documented examples."""

import doctest
import importlib
import math
import os
import pydoc

import control
import numpy as np
import pytest

import hcsynth

from conftest import BASE, EXAMPLES, ROOT, spec_dict

PAPER_HC_P5 = {
    "name": "paper_hc_p5", "sample_time": 0.001, "robot": {"velocity_damping": 0.05},
    "contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23},
    "operating_point": {"force": 5.0}, "design": {"poles": [-5.0, -5.0]},
    "observer": {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005},
    "limits": {"u_max": 50.0, "force_max": 15.0},
    "simulation": {"reference": {"initial": 0.5, "final": 5.0, "step_time": 0.5}},
}


def test_the_paper_design_from_a_dict_has_the_margins_python_control_finds():
    """Five lines from a dict to margins; python-control on Design.to_control() agrees with
    hcsynth's own margins (and so with `hcsynth design`)."""
    d = hcsynth.design(hcsynth.spec_from_dict(PAPER_HC_P5))
    sys = d.to_control()
    # every crossover python-control finds; the classical margins are at the highest gain
    # crossover, and the phase crossover of this loop is at Nyquist, where L is real
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(sys.loop, returnall=True)
    k = int(np.argmax(wgc))
    assert pm[k] == pytest.approx(d.margins.phase_margin_deg, abs=0.01)
    assert wgc[k] == pytest.approx(d.margins.gain_crossover_rad_s, rel=1e-4)
    nyquist = complex(sys.loop(-1.0))
    assert d.margins.phase_crossover_rad_s == pytest.approx(math.pi / d.sample_time)
    assert nyquist.real < 0 and abs(nyquist.imag) < 1e-12
    assert -20 * math.log10(abs(nyquist)) == pytest.approx(d.margins.gain_margin_db, abs=1e-6)
    # the same design as the example file (the dict is the file's content)
    f = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    assert d.spec == f.spec and d.spec.sha256() == f.spec.sha256()


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann"])
def test_to_control_objects_are_the_design(model):
    from conftest import make_design

    d = make_design(model)
    sys = d.to_control()
    assert sys.plant_d.dt == d.sample_time and sys.controller.dt == d.sample_time
    # G(s) and its ZOH: python-control's own c2d of the continuous plant
    zoh = control.c2d(sys.plant, d.sample_time, method="zoh")
    w = np.logspace(-1, 3, 50)
    assert np.allclose(zoh(np.exp(1j * w * d.sample_time)), sys.plant_d(np.exp(1j * w * d.sample_time)),
                       rtol=1e-8)
    # L(z) = D(z) G(z): the loop of the margins
    z = np.exp(1j * w * d.sample_time)
    assert np.allclose(sys.loop(z), d.loop().response(w), rtol=1e-8)
    # the closed loop from r to F has unit static gain and the design's closed-loop poles
    assert float(control.dcgain(sys.closed_loop)) == pytest.approx(1.0, rel=1e-9)
    poles = sorted(np.log(control.poles(sys.closed_loop).astype(complex)) / d.sample_time,
                   key=lambda s: (s.real, s.imag))
    assert np.allclose(poles, d.closed_loop_poles, rtol=1e-6, atol=1e-6)
    # the controller's sign convention: u = -D(z) y, so D at DC is large and positive here
    # (type 2: the active state integrates), and the closed loop from the loop matches
    assert np.allclose(control.feedback(sys.loop, 1)(z), (sys.loop(z) / (1 + sys.loop(z))), rtol=1e-8)


def test_a_dict_spec_is_validated_with_the_file_messages():
    bad = spec_dict(sample_time=-0.001)
    with pytest.raises(hcsynth.SpecError) as e:
        hcsynth.spec_from_dict(bad)
    assert str(e.value) == "<dict>: sample_time: found -0.001; allowed: a number > 0"
    import yaml

    with pytest.raises(hcsynth.SpecError) as f:
        hcsynth.parse_spec(yaml.safe_dump(bad), source="<dict>")
    assert str(f.value) == str(e.value)
    with pytest.raises(hcsynth.SpecError, match="contact.Kx: found an unknown key"):
        hcsynth.spec_from_dict({**BASE, "contact": {**BASE["contact"], "Kx": 1.0}})


def test_spec_replace_validates_like_a_file():
    spec = hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml")
    src = str(EXAMPLES / "paper-hc-p5.yaml")
    with pytest.raises(hcsynth.SpecError) as e:
        spec.replace(poles=[1.0, -5.0])
    assert str(e.value) == f"{src}: design.poles[0]: found 1.0; allowed: a stable pole: real part < 0"
    with pytest.raises(hcsynth.SpecError, match="sample_time: found -1.0; allowed: a number > 0"):
        spec.replace(sample_time=-1.0)
    with pytest.raises(hcsynth.SpecError, match="unknown field"):
        spec.replace(Ts=0.002)
    faster = spec.replace(poles=[-8.0, -8.0], observer={"gain": "time_varying", "P0": 2.0})
    assert faster.poles == (-8 + 0j, -8 + 0j) and faster.observer.P0 == 2.0 and faster.observer.Qx == 1e-6
    assert faster.replace(observer={"gain": "steady_state"}).observer.gain == "steady_state"
    assert spec.replace() == spec and spec.replace().sha256() == spec.sha256()
    # every example survives the round trip through its mapping
    for p in sorted(EXAMPLES.glob("*.yaml")):
        s = hcsynth.load_spec(p)
        assert hcsynth.spec_from_dict(s.as_mapping()).sha256() == s.sha256(), p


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


def test_help_documents_the_api():
    text = pydoc.render_doc(hcsynth, renderer=pydoc.plaintext)
    for name in hcsynth.__all__:
        assert name in text or (name == "__version__" and f"VERSION\n    {hcsynth.__version__}" in text), name
    for name in ("load_spec", "spec_from_dict", "design", "simulate", "generate", "verify", "lower"):
        doc = getattr(hcsynth, name).__doc__
        assert "Examples" in doc or ">>>" in doc, name


@pytest.mark.parametrize("module", ["hcsynth", "hcsynth.spec", "hcsynth.control.design", "hcsynth.sim.simulate",
                                    "hcsynth.verify", "hcsynth.lower.model"])
def test_docstring_examples_run(module, monkeypatch):
    monkeypatch.chdir(ROOT)
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result


def test_generate_writes_what_the_cli_writes(tmp_path):
    from conftest import run_cli

    spec = hcsynth.load_spec(EXAMPLES / "paper-kb-p5.yaml")
    paths = hcsynth.generate(spec, str(tmp_path / "api"), precision="float")
    assert run_cli("generate", EXAMPLES / "paper-kb-p5.yaml", "-o", tmp_path / "cli", "--precision", "float")[0] == 0
    assert [os.path.basename(p) for p in paths] == sorted(os.listdir(tmp_path / "cli"))
    for p in paths:
        assert open(p, "rb").read() == (tmp_path / "cli" / os.path.basename(p)).read_bytes()
