"""The reference filter (design.reference_filter: plant_zero): its pole against scipy's own
ZOH of the plant, the filtered closed loop against the placed poles alone, the scheduled
filter following r, the safety rules, bad input."""

import math

import numpy as np
import pytest
import scipy.signal
import yaml

from hcsynth import design, load_spec, lower, spec_from_dict
from hcsynth.backends.python import PythonController

from conftest import EXAMPLES, make_design, run_cli, spec_dict

SCHED = EXAMPLES / "hc-p5-scheduled.yaml"
# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


def _filtered(path, **changes):
    return load_spec(path).replace(reference_filter="plant_zero", **changes)


@pytest.mark.parametrize("model,poles", [("hunt_crossley", None), ("kelvin_boltzmann", None), ("qlv", None),
                                         ("hunt_crossley", [-40.0, -60.0])])
@pytest.mark.parametrize("force", [2.0, 5.0, 20.0])
def test_the_filter_pole_is_the_sampled_plants_zero_from_scipy(model, poles, force):
    """1 - c is the zero in (0, 1) of scipy's ZOH of G(s) = (lambda_tilde s + K_tilde) / den(s),
    and close to exp(-K_tilde/lambda_tilde Ts)."""
    d = make_design(model, poles, design={"reference_filter": "plant_zero"},
                    operating_point={"force": force})
    (c,) = d.reference_filter
    num, den = scipy.signal.cont2discrete((d.plant.num, d.plant.den), d.sample_time, method="zoh")[:2]
    zeros = np.roots(np.trim_zeros(np.ravel(num), "f"))
    inside = [z.real for z in zeros if abs(z.imag) < 1e-12 and 0 < z.real < 1]
    assert len(inside) == 1
    assert 1.0 - c == pytest.approx(inside[0], rel=1e-10)
    lin = d.linearization
    assert c == pytest.approx(-math.expm1(-lin.K_tilde / lin.lambda_tilde * d.sample_time), rel=1e-3)


def _linear_step(d, steps: int) -> np.ndarray:
    """The lowered controller on the nominal linear design plant (its delay buffer included),
    from rest at 0 N, r = 1 N from sample 0: F(k)."""
    ctl = PythonController(lower(d, "double"))
    ctl.init(0.0)
    Phi, Gamma, C = d.discrete.Phi, d.discrete.Gamma[:, 0], d.discrete.C[0]
    x = np.zeros(d.order)
    F = np.empty(steps)
    for k in range(steps):
        F[k] = C @ x
        u = ctl.step(F[k], 1.0)
        x = Phi @ x + Gamma * u
    return F


@pytest.mark.parametrize("force", [5.0, 20.0])
def test_the_filtered_step_is_the_placed_poles_alone(force):
    """Through the filter, the nominal step response is that of Lr N(z) c z / ((z - zeta) Delta(z))
    with the zero zeta divided out of N analytically (scipy's state-feedback transfer function,
    not the program): it rises without overshoot at 20 N, where the unfiltered loop overshoots."""
    spec = load_spec(EXAMPLES / "hc-p5-scheduled.yaml").replace(schedule=None, force=force)
    d = design(spec)
    (c,) = d.reference_filter
    zeta = 1.0 - c
    A = d.discrete.Phi - d.discrete.Gamma @ d.L
    num, den = scipy.signal.ss2tf(A, d.discrete.Gamma * d.Lr, d.discrete.C, np.zeros((1, 1)))
    num = np.trim_zeros(np.ravel(num), "f")
    quot, rem = np.polydiv(num, [1.0, -zeta])
    assert abs(rem[-1]) < 1e-12 * np.max(np.abs(num))  # the zero is the plant's: N(z) = (z - zeta) quot(z)
    steps = 4000
    # c z quot(z) / Delta(z): the filter's pole cancelled against the zero
    want = scipy.signal.dlsim((np.polymul([c, 0.0], quot), np.ravel(den), d.sample_time), np.ones(steps))[1][:, 0]
    got = _linear_step(d, steps)
    assert np.max(np.abs(got - want)) < 1e-9
    assert got[-1] == pytest.approx(1.0, abs=1e-3)
    assert np.max(got) <= 1.0 + 1e-9  # real placed poles: no overshoot once the zero is cancelled
    # the double pole at -5 rad/s alone: 1 - (1 + 5t) exp(-5t) rises 10-90 % in 3.358/5 s (README: 0.67 s)
    t10, t90 = (np.argmax(got >= lvl) * d.sample_time for lvl in (0.1, 0.9))
    assert t90 - t10 == pytest.approx(3.358 / 5.0, rel=0.02)
    raw = _linear_step(design(load_spec(EXAMPLES / "hc-p5-scheduled-unfiltered.yaml").replace(
        schedule=None, force=force)), steps)
    if force == 20.0:
        assert np.max(raw) > 1.05  # the zero at -2.6 rad/s, slower than the poles: over 5 %


def test_to_control_closed_loop_includes_the_filter():
    """python-control's closed loop from r to F: unit static gain, and the same step as the
    lowered controller on the linear plant."""
    import control

    d = design(_filtered(EXAMPLES / "paper-hc-p5.yaml"))
    cl = d.to_control().closed_loop
    assert float(control.dcgain(cl)) == pytest.approx(1.0, abs=1e-9)
    t, y = control.step_response(cl, T=np.arange(3000) * d.sample_time)
    assert np.max(np.abs(np.ravel(y) - _linear_step(d, 3000))) < 1e-9


def test_the_scheduled_filter_follows_the_reference_not_the_estimate():
    """With schedule_on: estimate, the loop's coefficients follow xa0 and the filter's
    coefficient r: one sample from rf = 3 N with r = 15 N and xa0 = 3 N moves rf by
    c(15 N) (15 - 3), c(15 N) halfway between the 10 and 20 N designs' own gains."""
    d = design(load_spec(SCHED))
    ctl = PythonController(lower(d, "double"))
    ctl.init(3.0)
    ctl.step(3.0, 15.0)
    c10, c20 = (g.reference_filter[0] for g in d.schedule[2:])
    assert ctl.filtered_reference == pytest.approx(3.0 + 0.5 * (c10 + c20) * 12.0, rel=1e-12)
    on_estimate = ctl.scheduled_coefficients(3.0, 15.0)
    on_reference = ctl.scheduled_coefficients(15.0, 15.0)
    sched = ctl.model.program.schedule
    for name, var in zip(sched.names, sched.on):
        if var == "r":
            assert on_estimate[name] == on_reference[name]
        else:
            assert var == "xa0"
    assert sched.on.count("r") == 1 and sched.variables == ("xa0", "r")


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


def test_the_filter_leaves_the_loop_and_its_margins_alone():
    base = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    filt = design(_filtered(EXAMPLES / "paper-hc-p5.yaml"))
    assert filt.margins == base.margins and np.array_equal(filt.L, base.L) and filt.Lr == base.Lr


@pytest.mark.parametrize("design_part,contact,why", [
    ({"poles": [-5.0, -5.0], "reference_filter": "yes"}, None, "design.reference_filter"),
    ({"poles": [-5.0, -5.0], "reference_filter": "plant_zero"}, {"model": "elastic", "K": 2000.0},
     "design.reference_filter"),
    # the tissue zero K_tilde/lambda_tilde ~ 1e7 rad/s is beyond 1 kHz: no sampled zero in (0, 1)
    ({"poles": [-5.0, -5.0], "reference_filter": "plant_zero"},
     {"model": "hunt_crossley", "K": 2000.0, "lambda": 0.001, "beta": 1.23}, "design.reference_filter"),
])
def test_a_filter_that_cannot_be_is_refused_naming_the_field(design_part, contact, why, tmp_path):
    d = spec_dict(design=design_part)
    if contact is not None:
        d["contact"] = contact
        d["simulation"] = {"tissue": contact}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("design", f)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and why in err and "Traceback" not in err


def test_a_spec_without_the_filter_keeps_its_hash_and_the_filter_round_trips():
    spec = load_spec(EXAMPLES / "paper-hc-p5.yaml")
    assert spec.replace(reference_filter="none").sha256() == spec.sha256()
    f = spec.replace(reference_filter="plant_zero")
    assert f.sha256() != spec.sha256()
    assert spec_from_dict(f.as_mapping()).reference_filter == "plant_zero"


@pytest.mark.parametrize("model", ["kelvin_voigt", "kelvin_boltzmann", "hunt_crossley"])
def test_the_init_specs_filter_line_designs_once_uncommented(model):
    from hcsynth.init import starting_spec
    from hcsynth.spec import parse_spec

    text = starting_spec(model)
    line = "  # reference_filter: plant_zero"
    assert line in text
    d = design(parse_spec(text.replace(line, "  reference_filter: plant_zero"), source="<init>"))
    assert len(d.reference_filter) == 1 and 0.0 < d.reference_filter[0] < 1.0
    assert "reference_filter" not in starting_spec("elastic")


def test_init_qlv_puts_its_third_pole_on_the_zero_and_so_suggests_no_filter():
    """Issue 21: init --model qlv suggested plant_zero while its third pole sits on that zero; the
    filter then added a slow pole (rise 0.66 s -> 3.4 s). Now init says none, and the combination
    is refused naming the field."""
    from hcsynth.errors import DesignError
    from hcsynth.init import starting_spec
    from hcsynth.sim.metrics import metrics
    from hcsynth.sim.simulate import simulate
    from hcsynth.spec import parse_spec

    text = starting_spec("qlv")
    line = "  # reference_filter: none"
    assert line in text and "# reference_filter: plant_zero" not in text
    d = design(parse_spec(text.replace(line, "  reference_filter: none"), source="<init>"))
    assert metrics(simulate(d), d.spec.simulation.reference)["rise_time_s"] < 1.0
    with pytest.raises(DesignError, match="design.reference_filter: plant_zero: design.poles already places"):
        design(parse_spec(text.replace(line, "  reference_filter: plant_zero"), source="<init>"))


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


def test_simulate_records_plots_and_writes_the_filtered_reference(tmp_path):
    """simulate --csv has rf last (from the first force to r exactly), --plot draws it; a spec
    without the filter keeps the contract's columns."""
    from test_cli_more import png_ok

    csv, png = tmp_path / "s.csv", tmp_path / "s.png"
    code, out, err = run_cli("simulate", SCHED, "--csv", csv, "--plot", png)
    assert code == 0, err
    rows = csv.read_text().splitlines()
    assert rows[0] == "t,r,F,u,y,p,faults,rf"
    data = np.array([[float(v) for v in row.split(",")] for row in rows[1:]])
    assert data[0, 7] == data[0, 4]  # rf(0) = y0 (at rest: the first measured force)
    assert data[-1, 1] == 20.0 and 0 < 20.0 - data[-1, 7] < 19.5 * math.exp(-2.5 * 5.5)  # the 20 N zero's pace
    step = np.nonzero(data[:, 1] == 20.0)[0][0]
    assert np.all(np.diff(data[step:, 7]) >= 0) and data[step + 100, 7] < 19.0  # the filter rises, no jump
    png_ok(png)
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--csv", csv)
    assert csv.read_text().splitlines()[0] == "t,r,F,u,y,p,faults"
