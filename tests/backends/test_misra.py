"""hcsynth/backends/misra.py: the runner finds what cppcheck's MISRA addon finds (a file that
breaks the rules is reported), the generated C has no finding, the deviation records are read."""

from __future__ import annotations

import pytest

from hcsynth import design, load_spec, lower
from hcsynth.backends.misra import check_folder, cppcheck, deviation_records, misra

from conftest import EXAMPLES


def _tool():
    tool = cppcheck()
    if tool is None:
        pytest.fail("cppcheck is missing: .ci/setup installs it")
    return tool


def test_a_rule_broken_is_a_finding(tmp_path):
    (tmp_path / "bad.c").write_text("int f(int x);\nint f(int x)\n{\n    if (x) { return 1; }\n    return 0;\n}\n")
    found = check_folder(tmp_path, _tool())
    assert found and any("misra-c2012-15.5" in line or "misra-c2012-14.4" in line for line in found), found


def test_the_generated_c_is_clean_and_its_deviation_is_recorded():
    """A life cycle on the glitch guard with the reference filter (every branch of the engage:
    non-finite, implausible, clamped; the filter's state engaged); both precisions."""
    _tool()
    d = design(load_spec(EXAMPLES / "hc-p5-glitch-guard.yaml").replace(
        reference_filter="plant_zero", lifecycle={"approach_velocity": 0.01, "contact_force": 0.2, "loss_force": 0.05}))
    out = misra([lower(d, "double"), lower(d, "float")])
    assert out["ran"] and out["findings"] == 0 and out["per_precision"] == {"double": 0, "float": 0}
    assert out["version"].startswith("Cppcheck")
    assert [r["id"] for r in out["deviations"]] == ["D1"]
    assert out["deviations"][0]["text"].startswith("MISRA C:2012 deviation record D1. Rule 2.5 (advisory)")
    assert "*" not in out["deviations"][0]["text"]


def test_deviation_records_are_read_from_a_header():
    text = "/* MISRA C:2012 deviation record D7. Rule 1.2 (advisory): x.\n * Scope: y. */\nint a;\n"
    assert deviation_records(text) == [{"id": "D7", "text": "MISRA C:2012 deviation record D7. Rule 1.2 (advisory): "
                                                            "x. Scope: y."}]
