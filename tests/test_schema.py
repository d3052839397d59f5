"""hcsynth/schema.py: the spec's JSON Schema, checked by the independent jsonschema validator."""

import copy
import jsonschema
import pytest

from hcsynth import yamlio
from hcsynth.schema import schema, schema_text
from hcsynth.spec import KEYS

from conftest import CONTACTS, ROOT, example_paths, run_cli, spec_dict
from helpers import _set


VALIDATOR = jsonschema.Draft202012Validator(schema())


BROKEN = {  # what the parser refuses (exit 2, naming the field) and the schema must refuse too
    "sample_time": "fast", "contact.model": "jelly", "contact.K": -1.0, "observer.gain": "fast",
    "design.poles": [1.0, -2.0], "codegen.precision": "half", "robot.delay_samples": 1.5,
    "limits.u_max": 0.0, "simulation.reference.final": "five", "name": "Hc-P5", "contact.beta": 100.0,
}


def test_the_schema_is_a_valid_draft_2020_12_schema_and_docs_holds_its_copy():
    jsonschema.Draft202012Validator.check_schema(schema())
    code, out, _ = run_cli("schema")
    assert code == 0 and out == schema_text() == (ROOT / "docs" / "spec.schema.json").read_text()


@pytest.mark.parametrize("path", example_paths(), ids=lambda p: p.stem)
def test_every_example_validates(path):
    data = yamlio.load(path.read_text())
    errors = list(VALIDATOR.iter_errors(data))
    assert not errors, [e.message for e in errors]


@pytest.mark.parametrize("model", [m for m in CONTACTS])
def test_every_init_spec_validates(model):
    code, out, err = run_cli("init", "--model", model)
    assert code == 0, err
    assert not list(VALIDATOR.iter_errors(yamlio.load(out)))


@pytest.mark.parametrize("path", list(BROKEN))
def test_what_the_parser_refuses_the_schema_refuses(path, tmp_path):
    import yaml

    d = spec_dict()
    _set(d, path, BROKEN[path])
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and path.split(".")[0] in err
    assert list(VALIDATOR.iter_errors(d))


@pytest.mark.parametrize("section", [s for s in KEYS])
def test_an_unknown_key_in_any_section_is_refused_by_both(section, tmp_path):
    import yaml

    d = spec_dict(simulation={"reference": {"final": 5.0}}, uncertainty={"samples": 4, "robot": {"gain": 1.0},
                                                                         "sensor": {"bias": 0.0},
                                                                         "reference": {"final": 5.0}},
                  limits={"u_max": 50.0}, codegen={"precision": "double"})
    good = copy.deepcopy(d)
    assert not list(VALIDATOR.iter_errors(good))
    _set(d, f"{section}.typo_key" if section else "typo_key", 1.0)
    p = tmp_path / "typo.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and "typo_key" in err
    assert list(VALIDATOR.iter_errors(d))
