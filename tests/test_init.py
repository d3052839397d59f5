"""hcsynth/init.py: `hcsynth init`, a commented starting spec per law."""

import pytest

from hcsynth import design

from conftest import run_cli


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann", "kelvin_voigt", "elastic", "qlv"])
def test_init_writes_a_spec_design_accepts_as_it_is(model, tmp_path):
    p = tmp_path / f"{model}.yaml"
    code, out, err = run_cli("init", "--model", model, "-o", p)
    assert code == 0, err
    assert "docs/spec.md" in p.read_text()
    code, out, err = run_cli("design", p, "--json")
    assert code == 0 and err == "", err
    assert run_cli("init", "--model", model, "-o", p)[0] == 2  # never over an existing file without --force


@pytest.mark.parametrize("name", ["Bad-Name", "x_active", "a" * 40, "a\nb: 1"])
def test_init_refuses_a_name_design_would_refuse(name, tmp_path):
    """Issue 28: init --name exited 0 with a spec design refuses (a newline even injected keys)."""
    out = tmp_path / "s.yaml"
    code, _, err = run_cli("init", "--model", "elastic", "--name", name, "-o", out)
    assert code == 2 and "--name" in err and len(err.strip().splitlines()) == 1 and not out.exists()


def test_init_to_a_folder_says_folder(tmp_path):
    code, _, err = run_cli("init", "--model", "elastic", "-o", tmp_path)
    assert code == 2 and "folder" in err and "existing file" not in err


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


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann", "qlv"])
def test_the_init_specs_lifecycle_and_requirements_design_once_uncommented(model):
    """The commented life cycle and requirements, uncommented, are a valid spec: its controller has
    the modes, the requirements their ids; the generated code's hash is the one without them but
    for the life cycle (requirements are analysis)."""
    from hcsynth.init import starting_spec
    from hcsynth.lower.model import lower
    from hcsynth.spec import parse_spec

    text = starting_spec(model)
    tail = text[text.index("# lifecycle:"):]
    opened = text.replace(tail, "\n".join(line[2:] if line.startswith("# ") else line for line in tail.splitlines()))
    spec = parse_spec(opened, source="<init>")
    assert spec.lifecycle.contact_force == 0.2 and [r.id for r in spec.requirements] == ["R-1", "R-2"]
    assert lower(design(spec)).lifecycle is not None
    plain = parse_spec(text, source="<init>")
    assert spec.replace(lifecycle=None).generation_sha256() == plain.generation_sha256()
