"""Everyday frictions: output files honour the umask and keep a replaced file's mode; the plot
format follows the extension."""

import os
import stat

import pytest

from conftest import EXAMPLES, run_cli


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


def test_generated_files_honour_the_umask_and_keep_a_replaced_files_mode(tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "ctl"
        from hcsynth import backends, design, load_spec, lower
        from hcsynth.files import write_text

        d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
        backends.write(backends.render(lower(d), "c"), str(out))
        assert _mode(out) == 0o755
        assert all(_mode(p) == 0o644 for p in out.iterdir())
        (out / "paper_hc_p5.c").chmod(0o664)
        backends.write(backends.render(lower(d), "c"), str(out))
        assert _mode(out / "paper_hc_p5.c") == 0o664 and _mode(out / "paper_hc_p5.h") == 0o644
        f = tmp_path / "x.csv"
        write_text(str(f), "a\n")
        assert _mode(f) == 0o644
        f.chmod(0o660)
        write_text(str(f), "b\n")
        assert _mode(f) == 0o660
    finally:
        os.umask(old)


@pytest.mark.parametrize("ext,magic", [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_the_plot_format_follows_the_extension(ext, magic, tmp_path):
    p = tmp_path / f"step.{ext}"
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--plot", p)
    assert code == 0, err
    assert p.read_bytes()[:len(magic)] == magic


def test_an_unknown_plot_extension_is_refused_before_any_work(tmp_path):
    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--plot", tmp_path / "x.jpg")
    assert code == 2 and out == "" and "--plot" in err and ".svg" in err
    assert not (tmp_path / "x.jpg").exists()


def test_simulate_shows_the_safety_summary_and_fails_on_request(tmp_path):
    """A run that saturates, trips the force limit and is unstable with its true delay: shown in
    the text and JSON, and --fail-on turns it into exit 1 naming what happened."""
    import json

    import yaml

    from conftest import spec_dict

    d = spec_dict(design={"poles": [-8.0, -8.0]}, limits={"u_max": 2.0, "force_max": 5.2},
                  simulation={"delay_samples": 5})
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("simulate", p, "--json", "--fail-on", "none")
    assert code == 0, err
    safe = json.loads(out)["safety"]
    assert safe["faults_seen"] == ["FORCE_LIMIT", "SATURATED"] and safe["saturated_s"] > 1.0
    assert safe["force_limit"] and safe["saturated"] and safe["unstable"] and not safe["contact_loss"]
    assert safe["peak_n"] > safe["force_max_n"] == 5.2
    code, out, err = run_cli("simulate", p, "--fail-on", "contact_loss,unstable")
    assert code == 1 and "FLAGGED: force_limit, saturated, unstable" in out
    assert err.strip().splitlines()[-1].endswith("--fail-on unstable")
    code, _, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--fail-on", "contact_loss,force_limit,"
                                                                                  "saturated,unstable")
    assert code == 0, err
    code, _, err = run_cli("simulate", p, "--fail-on", "typo")
    assert code == 2 and "--fail-on" in err


def test_a_force_limit_at_the_operating_force_warns():
    from hcsynth.cli.report import warnings_for

    from conftest import make_design

    d = make_design(limits={"u_max": 50.0, "force_max": 5.0})
    assert any("at or below the operating force" in w for w in warnings_for(d))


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


@pytest.mark.parametrize("model", ["hunt_crossley", "kelvin_boltzmann", "kelvin_voigt", "elastic", "qlv"])
def test_init_writes_a_spec_design_accepts_as_it_is(model, tmp_path):
    p = tmp_path / f"{model}.yaml"
    code, out, err = run_cli("init", "--model", model, "-o", p)
    assert code == 0, err
    assert "docs/spec.md" in p.read_text()
    code, out, err = run_cli("design", p, "--json")
    assert code == 0 and err == "", err
    assert run_cli("init", "--model", model, "-o", p)[0] == 2  # never over an existing file without --force


def test_generate_and_verify_speak_json(tmp_path):
    import json

    code, out, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", tmp_path / "g", "--json")
    assert code == 0, err
    g = json.loads(out)
    assert g["target"] == "c" and len(g["files"]) == 3 and g["hcsynth_version"]
    code, out, err = run_cli("verify", EXAMPLES / "paper-hc-p5.yaml", "--json")
    assert code == 0, err
    v = json.loads(out)
    assert v["ok"] and [c["max_abs_diff"] for c in v["comparisons"]] == [0.0, 0.0]
