"""hcsynth/spec.py: the spec's keys, their validation, the canonical form, Spec.replace."""

import math
import numpy as np
import pytest
import time
import yaml

import hcsynth
from hcsynth import load_spec, spec_from_dict

from conftest import BASE, EXAMPLES, ROOT, spec_dict, run_cli, make_design
from helpers import _set, one_line_exit_2, spec_file


PAPER = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


BAD = {
    "unsorted": ([5.0, 2.0, 10.0], "operating_point.schedule[1]"),
    "repeated": ([2.0, 5.0, 5.0, 10.0], "operating_point.schedule[2]"),
    "non-positive": ([0.0, 5.0, 10.0], "operating_point.schedule[0]"),
    "not-covering": ([6.0, 10.0], "operating_point.schedule"),
    "too-many": ([1.0 + i for i in range(65)], "operating_point.schedule"),
    "one-point": ([5.0], "operating_point.schedule"),
}


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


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
    # every example survives the round trip through its mapping (read beside its file: a surface
    # file's path is relative to the spec)
    for p in sorted(EXAMPLES.glob("*.yaml")):
        s = hcsynth.load_spec(p)
        assert hcsynth.spec_from_dict(s.as_mapping(), source=str(p)).sha256() == s.sha256(), p


def test_the_key_tables_of_docs_are_what_the_spec_description_prints():
    """docs/spec.md's two key tables are made by `hcsynth schema --markdown` from the keys'
    metadata (hcsynth/spec.py): a key added to a dataclass appears there, and a test fails
    until the docs are regenerated."""
    code, out, _ = run_cli("schema", "--markdown")
    assert code == 0
    docs = (ROOT / "docs" / "spec.md").read_text()
    begin, end = "equal -->\n", "<!-- end of the key table -->"
    tables = [part.split(begin, 1)[1] for part in docs.split(end)[:-1]]
    assert "\n".join(tables) == out
    rows = out.count("\n| `")
    from hcsynth.spec import KEYS
    leaves = sum(len(r) + len(o) for p, (r, o) in KEYS.items()) - (len(KEYS) - 1)  # every key but the sections
    assert rows >= leaves  # every key has its row (composite keys have one row per part)


def test_every_kind_of_key_is_parsed_written_and_typed():
    from hcsynth import schema as sch
    from hcsynth.spec import Spec, _Parser, walk

    kinds = {k.kind for _, k, _ in walk(Spec)}
    assert kinds - {"section"} <= set(sch.KINDS)
    assert all(hasattr(_Parser, "kind_" + kind) for kind in kinds)
    checks = {k.check for _, k, _ in walk(Spec) if k.check}
    assert all(hasattr(_Parser, "check_" + c) for c in checks)


def test_a_true_delay_of_zero_under_a_designed_delay_survives_the_round_trip():
    """simulation.delay_samples defaults to robot.delay_samples: written whenever it differs from
    that default (it was written only when nonzero, and a true delay of 0 under a designed delay
    of 2 read back as 2)."""
    from hcsynth.spec import spec_from_dict

    d = spec_dict(robot={"velocity_damping": 0.05, "delay_samples": 2},
                  design={"poles": [-5.0, -5.0]}, simulation={"delay_samples": 0})
    s = spec_from_dict(d)
    assert s.simulation.delay_samples == 0 and s.delay_samples == 2
    again = spec_from_dict(s.as_mapping())
    assert again == s and again.simulation.delay_samples == 0
    assert s.replace(force=6.0).simulation.delay_samples == 0
    same = spec_from_dict(spec_dict(robot={"velocity_damping": 0.05, "delay_samples": 2}))
    assert same.simulation.delay_samples == 2 and "delay_samples" not in same.as_mapping()["simulation"]


def test_replace_takes_a_section_as_the_dataclass_it_reads_back():
    from hcsynth.spec import load_spec

    spec = load_spec(ROOT / "examples" / "paper-hc-p5.yaml")
    assert spec.replace(observer=spec.observer) == spec  # P0 is not written for a steady-state gain
    tv = spec.replace(observer={"gain": "time_varying", "P0": 2.0})
    assert tv.observer.P0 == 2.0 and tv.replace(observer={"gain": "steady_state"}).observer.P0 == 1.0
    sched = spec.replace(schedule=[2.0, 10.0], schedule_on="reference")
    assert sched.schedule_on == "reference" and sched.replace(schedule=None).schedule == ()  # schedule_on goes too
    assert spec.replace(indentation_max=0.02).indentation_max == 0.02


@pytest.mark.parametrize("where,value", [("codegen", 0), ("codegen", []), ("simulation.reference", False),
                                         ("uncertainty.robot", "")])
def test_a_section_given_as_something_else_than_a_mapping_is_refused(where, value, tmp_path):
    """An optional section may be absent or empty (null); a number, list or string there is
    a mistake, not an empty section (it was read as one)."""
    from hcsynth.errors import SpecError
    from hcsynth.spec import spec_from_dict

    d = spec_dict(uncertainty={"samples": 4})
    _set(d, where, value)
    with pytest.raises(SpecError, match=where.replace(".", r"\.") + ": found .*; allowed: a mapping"):
        spec_from_dict(d)
    _set(d, where, None)
    spec_from_dict(d)


def test_yaml_numbers_are_read_as_yaml_1_2(tmp_path):
    text = (EXAMPLES / "paper-hc-p5.yaml").read_text().replace("Qx: 1.0e-6", "Qx: 1e-6").replace("K: 2000.0",
                                                                                                  "K: 2e3")
    p = tmp_path / "a.yaml"
    p.write_text(text)
    code, out, err = run_cli("design", p, "--json")
    assert code == 0, err
    q = tmp_path / "octal.yaml"
    q.write_text((EXAMPLES / "paper-hc-p5.yaml").read_text().replace("K: 2000.0", "K: 03720"))
    import hcsynth

    assert hcsynth.load_spec(q).contact.params["K"] == 3720.0  # decimal, not octal
    r = tmp_path / "sexa.yaml"
    r.write_text((EXAMPLES / "paper-hc-p5.yaml").read_text().replace("K: 2000.0", "K: 33:20"))
    one_line_exit_2(["design", r], "contact.K")


def test_duplicate_keys_are_refused_naming_both_lines(tmp_path):
    p = tmp_path / "dup.yaml"
    text = (EXAMPLES / "paper-hc-p5.yaml").read_text()
    p.write_text(text.replace("sample_time: 0.001\n", "sample_time: 0.001\nsample_time: 0.002\n"))
    err = one_line_exit_2(["design", p], "sample_time")
    assert "twice (lines 4 and 5)" in err


def test_deep_nesting_is_one_line(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("name: " + "[" * 1000 + "]" * 1000 + "\n")
    one_line_exit_2(["design", p], "<yaml>")


@pytest.mark.parametrize("duration,ts", [(1e-4, 0.001), (1e6, 0.001), (6.0, 1e-9)])
def test_simulations_too_short_or_too_long_are_refused_up_front(duration, ts, tmp_path):
    data = {**PAPER, "sample_time": ts, "simulation": {**PAPER["simulation"], "duration": duration}}
    if duration < 1:
        data["simulation"]["reference"] = {"initial": 0.5, "final": 5.0, "step_time": 0.0}
    one_line_exit_2(["simulate", spec_file(tmp_path, data)], "simulation.duration", seconds=5.0)


def test_force_valid_max_must_sit_above_the_force_limit_and_the_operating_force(tmp_path):
    for lim, needle in (({"force_max": 15.0, "force_valid_max": 15.0}, "above limits.force_max"),
                        ({"force_valid_max": 4.0}, "above operating_point.force"),
                        ({"force_valid_max": -1.0}, "a number > 0")):
        spec = tmp_path / "s.yaml"
        spec.write_text(yaml.safe_dump(spec_dict(limits=lim)))
        code, _, err = run_cli("design", spec)
        assert code == 2 and "limits.force_valid_max" in err and needle in err, err


def test_delay_poles_from_the_spec():
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2}, design={"poles": [-5.0, -5.0],
                                                                                  "delay_poles": [-300.0, -400.0]})
    placed = np.sort(np.linalg.eigvals(d.discrete.Phi - d.discrete.Gamma @ d.L).real)
    want = np.sort([math.exp(-5e-3), math.exp(-5e-3), math.exp(-0.3), math.exp(-0.4)])
    assert np.allclose(placed, want, atol=1e-6)


@pytest.mark.parametrize("where,value,allowed", [
    ("robot", -1, "an integer number of samples >= 0"),
    ("robot", 1.5, "an integer number of samples >= 0"),
    ("robot", 2000, "at most 32 samples"),
    ("robot", 33, "at most 32 samples"),
    ("simulation", -2, "an integer number of samples >= 0"),
    ("simulation", 101, "at most 100 samples"),
])
def test_bad_delays_exit_2_naming_the_field(where, value, allowed, tmp_path):
    import yaml

    d = spec_dict()
    if where == "robot":
        d["robot"] = {"velocity_damping": 0.05, "delay_samples": value}
    else:
        d["simulation"] = {"delay_samples": value}
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("design", p)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{where}.delay_samples: found" in err and allowed in err


def test_a_delay_of_more_than_one_second_is_refused():
    with pytest.raises(hcsynth.SpecError, match="robot.delay_samples: found 30; allowed: at most 25 samples"):
        make_design(sample_time=0.04, robot={"velocity_damping": 0.05, "delay_samples": 30})
    with pytest.raises(hcsynth.SpecError, match="design.delay_poles"):
        make_design(robot={"velocity_damping": 0.05, "delay_samples": 2},
                    design={"poles": [-5.0, -5.0], "delay_poles": [-300.0]})


@pytest.mark.parametrize("case", list(BAD))
def test_bad_schedules_exit_2_naming_the_field(case, tmp_path):
    values, field = BAD[case]
    d = spec_dict(operating_point={"force": 5.0, "schedule": values})
    p = tmp_path / f"{case}.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and f": {field}: " in err and len(err.strip().splitlines()) == 1, err


def test_a_spec_without_the_filter_keeps_its_hash_and_the_filter_round_trips():
    spec = load_spec(EXAMPLES / "paper-hc-p5.yaml")
    assert spec.replace(reference_filter="none").sha256() == spec.sha256()
    f = spec.replace(reference_filter="plant_zero")
    assert f.sha256() != spec.sha256()
    assert spec_from_dict(f.as_mapping()).reference_filter == "plant_zero"


@pytest.mark.parametrize("entry,field", [
    ({"robot": {"gain": {"dist": "gauss", "mean": 1, "std": 0.1}}}, "uncertainty.robot.gain.dist"),
    ({"robot": {"gain": {"dist": "uniform", "low": 1.3, "high": 0.7}}}, "uncertainty.robot.gain.high"),
    ({"sensor": {"bias": {"dist": "normal", "mean": 0, "std": -1}}}, "uncertainty.sensor.bias.std"),
    ({"robot": {"delay_samples": 1.5}}, "uncertainty.robot.delay_samples"),
    ({"robot": {"delay_samples": {"dist": "uniform", "low": 0, "high": 3}}}, "uncertainty.robot.delay_samples.dist"),
    ({"tissue": {"population": "missing.yaml"}}, "uncertainty.tissue.population"),
    ({"tissue": {"model": "hunt_crossley", "K": {"dist": "normal", "mean": 100, "std": 50}}}, "uncertainty.tissue.K"),
    ({"samples": 0}, "uncertainty.samples"),
    ({"typo": 1}, "uncertainty.typo"),
])
def test_bad_uncertainty_entries_exit_2_naming_the_field(entry, field, tmp_path):
    data = yaml.safe_load(ROBUST.read_text())
    data["uncertainty"].update(entry)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    t0 = time.monotonic()
    code, out, err = run_cli("robustness", p, "--samples", "2")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f": {field}:" in err, err
    assert time.monotonic() - t0 < 5


def test_requirements_are_analysis_and_keep_their_ids_texts_and_order():
    """requirements: expressions or {id, text, require}; ids R-1, R-2, ... by position unless given;
    analysis-only (the generation hash, the goldens' banners, unchanged); read back equal."""
    spec = hcsynth.load_spec(EXAMPLES / "robust-hc-p5.yaml")
    req = spec.replace(requirements=["p_unstable<=0.1", {"id": "SR-7", "text": "t", "require": "verified"},
                                     {"require": " misra_clean "}])
    assert [(r.id, r.text, r.require) for r in req.requirements] == [
        ("R-1", "", "p_unstable<=0.1"), ("SR-7", "t", "verified"), ("R-3", "", "misra_clean")]
    assert req.generation_sha256() == spec.generation_sha256() and req.sha256() != spec.sha256()
    assert hcsynth.spec_from_dict(req.as_mapping(), source=spec.source).requirements == req.requirements
    with pytest.raises(hcsynth.SpecError, match=r"requirements\[0\]: found 'p_unstable =< 1'"):
        spec.replace(requirements=["p_unstable =< 1"])


def test_a_requirement_name_is_checked_where_it_is_read():
    """The syntax at load time; the name when a command reads it, naming the spec and the entry."""
    from hcsynth.robust.report import Requirement, spec_requirements

    spec = hcsynth.load_spec(EXAMPLES / "robust-hc-p5.yaml").replace(requirements=["verified", "tea.p95<1"])
    with pytest.raises(hcsynth.SpecError, match=r"robust-hc-p5.yaml: requirements\[1\]: found 'tea.p95<1'"):
        spec_requirements(spec)
    kinds = [Requirement(t).kind for t in ("p_unstable<=0", "mfe_n.p95<1", "certified", "verified", "misra_clean",
                                           "phase_margin_deg.design>=45", "disk_alpha.design>0.5",
                                           "flash_bytes.m4<=4096", "ram_bytes.host<100")]
    assert kinds == ["robustness", "robustness", "certified", "verified", "misra", "design", "design", "footprint",
                     "footprint"]
    with pytest.raises(hcsynth.SpecError, match="hcsynth report"):
        Requirement("verified").check_measured("both")
