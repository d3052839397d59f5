"""The spec's JSON Schema (checked by the independent jsonschema validator) and shell completion."""

import copy
import subprocess

import jsonschema
import pytest

from hcsynth import yamlio
from hcsynth.schema import schema, schema_text
from hcsynth.spec import KEYS

from conftest import CONTACTS, ROOT, example_paths, run_cli, spec_dict

VALIDATOR = jsonschema.Draft202012Validator(schema())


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


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value


BROKEN = {  # what the parser refuses (exit 2, naming the field) and the schema must refuse too
    "sample_time": "fast", "contact.model": "jelly", "contact.K": -1.0, "observer.gain": "fast",
    "design.poles": [1.0, -2.0], "codegen.precision": "half", "robot.delay_samples": 1.5,
    "limits.u_max": 0.0, "simulation.reference.final": "five", "name": "Hc-P5", "contact.beta": 100.0,
}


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


def _complete(words, cword):
    script = run_cli("completion", "bash")[1]
    cmd = f'{script}\nCOMP_WORDS=({" ".join(words)}); COMP_CWORD={cword}; _hcsynth; echo "${{COMPREPLY[@]}}"'
    return subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, check=True).stdout.split()


def test_bash_completion_offers_commands_options_and_choices():
    assert _complete(["hcsynth", "ide"], 1) == ["identify"]
    assert "qlv" in _complete(["hcsynth", "identify", "x.csv", "--model", '""'], 4)
    assert _complete(["hcsynth", "design", "--js"], 2) == ["--json"]
    assert _complete(["hcsynth", "generate", "x.yaml", "--target", '""'], 4) == ["c", "eigen"]
    zsh = run_cli("completion", "zsh")[1]
    assert zsh.startswith("# zsh") and "bashcompinit" in zsh and "complete -o filenames -F _hcsynth hcsynth" in zsh


def test_completion_offers_the_fail_on_words():
    words = _complete(["hcsynth", "simulate", "x.yaml", "--fail-on", '""'], 4)
    assert {"none", "unstable,static_error", "contact_loss", "static_error"} <= set(words)
    assert "--worst-by" in _complete(["hcsynth", "robustness", "--wor"], 2)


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
