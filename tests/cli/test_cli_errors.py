"""The command line, end to end: bad input is one line on stderr, exit 2, nothing written."""

import pytest
import yaml
from pathlib import Path

from conftest import EXAMPLES, run_cli, spec_dict
from helpers import one_line_exit_2, spec_file


BAD = Path(__file__).parents[1] / "bad_specs"


BAD_SPECS = sorted(p for p in BAD.iterdir() if p.suffix == ".yaml")


def expected_field(path: Path) -> str:
    if path.is_dir():
        return "<file>"
    for line in path.read_bytes().decode("latin-1").splitlines():
        if line.startswith("# expect-field:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError(f"{path} names no expected field")


PAPER = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())


def test_the_corpus_has_at_least_30_bad_specs():
    assert len(BAD_SPECS) >= 30


@pytest.mark.parametrize("path", BAD_SPECS, ids=lambda p: p.stem)
def test_bad_spec_exits_2_with_one_line_naming_file_and_field(path, tmp_path):
    out_csv, out_png = tmp_path / "t.csv", tmp_path / "t.png"
    code, out, err = run_cli("simulate", path, "--csv", out_csv, "--plot", out_png)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert str(path) in lines[0] or path.name in lines[0]
    assert expected_field(path) in lines[0]
    assert out == ""
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a temporary file
    assert not Path("/tmp/hcsynth-pwned").exists()


def test_bad_arguments_are_one_line_and_exit_2():
    code, out, err = run_cli("design")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    code, out, err = run_cli("frobnicate", "x.yaml")
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_missing_spec_file():
    code, _, err = run_cli("design", "no/such/spec.yaml")
    assert code == 2 and "no/such/spec.yaml" in err and len(err.strip().splitlines()) == 1


def test_an_integer_beyond_the_double_range_is_one_line(tmp_path):
    import yaml

    d = spec_dict()
    text = yaml.safe_dump(d).replace("sample_time: 0.001", "sample_time: " + "1" * 400)
    assert "1" * 400 in text
    spec = tmp_path / "big.yaml"
    spec.write_text(text)
    code, _, err = run_cli("design", spec)
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "sample_time" in err and "an integer of 400 digits" in err


@pytest.mark.parametrize("change,field", [
    ({"observer": {"Qx": 1e-6, "Qp": 1e-2, "R": 1e300}}, "observer"),
    ({"contact": {"model": "hunt_crossley", "K": 1e308, "lambda": 40000.0, "beta": 1.23}}, "contact.K"),
    ({"contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 100.0}}, "contact.beta"),
])
def test_extreme_numbers_end_in_one_line_quickly(change, field, tmp_path):
    err = one_line_exit_2(["design", spec_file(tmp_path, {**PAPER, **change})], field)
    assert "CasADi" not in err


@pytest.mark.parametrize("args,field", [(["--noise", "-1"], "--noise"), (["--noise", "nan"], "--noise"),
                                        (["--sample-time", "0"], "--sample-time"),
                                        (["--sample-time", "100"], "--sample-time"),
                                        (["--sample-time", "1e-9"], "--sample-time"), (["--seed", "-5"], "--seed")])
def test_relaxation_test_refuses_bad_numbers(args, field, tmp_path):
    one_line_exit_2(["relaxation-test", "--tissue", "hunt_crossley", "K=2000", "lambda=40000", "beta=1.23",
                     "-o", tmp_path / "r.csv", *args], field)
    assert not (tmp_path / "r.csv").exists()


def test_json_never_carries_infinity_or_nan(tmp_path):
    import json

    d = spec_dict(contact={"model": "elastic", "K": 628.92})
    code, out, err = run_cli("design", spec_file(tmp_path, d), "--json")
    assert code == 0, err
    assert "Infinity" not in out and "NaN" not in out
    json.loads(out)


def test_smaller_frictions(tmp_path):
    """A typo gets a did-you-mean; an empty block says so, not 'None'; a folder holding only a
    .gitkeep and a README is generated into; numpy values print plainly; a UTF-8 BOM in a CSV
    is read."""
    text = (EXAMPLES / "paper-hc-p5.yaml").read_text()
    p = tmp_path / "typo.yaml"
    p.write_text(text.replace("  velocity_damping: 0.05", "  velocty_damping: 0.05"))
    code, _, err = run_cli("design", p)
    assert code == 2 and "did you mean 'velocity_damping'?" in err
    q = tmp_path / "empty.yaml"
    q.write_text(text.replace("design:\n  poles: [-5.0, -5.0]\n", "design:\n"))
    code, _, err = run_cli("design", q)
    assert code == 2 and "design: found nothing (an empty value)" in err and "None" not in err
    out = tmp_path / "ctl"
    out.mkdir()
    (out / ".gitkeep").write_text("")
    (out / "README.md").write_text("our controllers\n")
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out)
    assert code == 0, err
    assert (out / "README.md").read_text() == "our controllers\n" and (out / "paper_hc_p5.c").exists()
    import numpy as np

    from hcsynth.spec import _show  # noqa: the message helper itself

    assert _show(np.float64(0.5)) == "0.5"
    csv = tmp_path / "bom.csv"
    code, _, err = run_cli("relaxation-test", "--tissue", "hunt_crossley", "K=2000", "lambda=40000", "beta=1.23",
                           "-o", csv)
    assert code == 0, err
    csv.write_bytes(b"\xef\xbb\xbf" + csv.read_bytes())
    code, out, err = run_cli("identify", csv, "--model", "hunt_crossley")
    assert code == 0, err
    assert "hold MFE" in out


def test_relaxation_test_refuses_bad_tissue_arguments(tmp_path):
    code, _, err = run_cli("relaxation-test", "--tissue", "hunt_crossley", "K=2000", "lambda=4e4", "-o",
                           tmp_path / "x.csv")
    assert code == 2 and "beta" in err
    code, _, err = run_cli("relaxation-test", "--tissue", "jelly", "K=1", "-o", tmp_path / "x.csv")
    assert code == 2 and "jelly" in err
    assert not (tmp_path / "x.csv").exists()
