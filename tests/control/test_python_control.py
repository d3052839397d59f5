"""hcsynth/control/python_control.py: the design as python-control objects, and python-control's
own numbers."""

from __future__ import annotations

import control
import math
import numpy as np
import pytest

import hcsynth
from hcsynth import design, load_spec

from conftest import EXAMPLES
from helpers import _linear_step


PAPER_HC_P5 = {
    "name": "paper_hc_p5", "sample_time": 0.001, "robot": {"velocity_damping": 0.05},
    "contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23},
    "operating_point": {"force": 5.0}, "design": {"poles": [-5.0, -5.0]},
    "observer": {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005},
    "limits": {"u_max": 50.0, "force_max": 15.0},
    "simulation": {"reference": {"initial": 0.5, "final": 5.0, "step_time": 0.5}},
}


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


def _filtered(path, **changes):
    return load_spec(path).replace(reference_filter="plant_zero", **changes)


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


def test_to_control_closed_loop_includes_the_filter():
    """python-control's closed loop from r to F: unit static gain, and the same step as the
    lowered controller on the linear plant."""
    import control

    d = design(_filtered(EXAMPLES / "paper-hc-p5.yaml"))
    cl = d.to_control().closed_loop
    assert float(control.dcgain(cl)) == pytest.approx(1.0, abs=1e-9)
    t, y = control.step_response(cl, T=np.arange(3000) * d.sample_time)
    assert np.max(np.abs(np.ravel(y) - _linear_step(d, 3000))) < 1e-9
