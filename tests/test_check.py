"""hcsynth/check.py: `hcsynth check`, generated folders against their spec and generator."""

import json
import re
import shutil

from conftest import EXAMPLES, ROOT, run_cli


SPEC = EXAMPLES / "paper-hc-p5.yaml"


def gen(tmp_path, spec=SPEC, name="ctl", *extra):
    out = tmp_path / name
    code, _, err = run_cli("generate", spec, "-o", out, *extra)
    assert code == 0, err
    return out


def test_a_current_folder_passes_and_the_committed_goldens_are_current(tmp_path):
    out = gen(tmp_path)
    code, text, err = run_cli("check", out, SPEC, "--json")
    assert code == 0, err
    r = json.loads(text)
    assert r["ok"] and len(r["files"]) == 3 and all(f["ok"] for f in r["files"])
    # the banner's spec file is found by itself from the repository (generated/ beside examples/)
    code, _, err = run_cli("check", ROOT / "generated" / "paper-kb-p5" / "eigen-float", cwd=ROOT)
    assert code == 0, err


def test_an_edited_banner_is_caught(tmp_path):
    out = gen(tmp_path)
    h = out / "paper_hc_p5.h"
    h.write_text(h.read_text().replace("F_d = 5 N", "F_d = 6 N"))
    code, text, err = run_cli("check", out, SPEC)
    assert code == 1 and "paper_hc_p5.h: FAIL: edited since it was generated" in text
    assert "paper_hc_p5.h" in err.strip().splitlines()[-1]


def test_a_mixed_set_a_changed_spec_and_an_old_generator_are_caught(tmp_path):
    a, b = gen(tmp_path), gen(tmp_path, EXAMPLES / "paper-hc-p8.yaml", "other")
    shutil.copy(b / "CMakeLists.txt", a / "CMakeLists.txt")
    code, text, _ = run_cli("check", a, SPEC)
    assert code == 1 and "a mixed set" in text
    c = gen(tmp_path, SPEC, "c3")
    changed = tmp_path / "paper-hc-p5.yaml"
    changed.write_text(SPEC.read_text().replace("Qp: 1.0e-2", "Qp: 2.0e-2"))
    code, text, _ = run_cli("check", c, changed)
    assert code == 1 and "has changed since generation" in text
    templates = tmp_path / "templates"
    shutil.copytree(ROOT / "templates", templates)
    t = templates / "c" / "controller.c.j2"
    t.write_text(t.read_text().replace("return s->faults;", "return s->faults | 0u;"))
    import os
    import subprocess
    import sys

    p = subprocess.run([sys.executable, str(ROOT / "cli.py"), "check", str(c), str(SPEC)], capture_output=True,
                       text=True, env={**os.environ, "HCSYNTH_TEMPLATES": str(templates), "PYTHONPATH": str(ROOT)})
    assert p.returncode == 1 and "paper_hc_p5.c: FAIL: out of date" in p.stdout
    assert "paper_hc_p5.h: ok" in p.stdout


def test_a_foreign_file_and_a_missing_folder(tmp_path):
    out = gen(tmp_path)
    (out / "notes.txt").write_text("mine\n")
    code, text, _ = run_cli("check", out, SPEC)
    assert code == 1 and "notes.txt: FAIL: not a file hcsynth generated" in text
    code, _, err = run_cli("check", tmp_path / "nope", SPEC)
    assert code == 2 and "no such folder" in err


def test_the_hash_covers_exactly_what_the_code_is_made_from(tmp_path):
    """Issue 21: editing the analysis-only sections (simulation, uncertainty, hence a population
    file too) leaves a generated folder current; editing what the code is made from does not."""
    import yaml

    data = yaml.safe_load((EXAMPLES / "robust-hc-p5.yaml").read_text())
    spec = tmp_path / "robust.yaml"
    spec.write_text(yaml.safe_dump(data))
    out = gen(tmp_path, spec)
    data["uncertainty"]["samples"] = 7
    data["simulation"]["duration"] = 2.5
    spec.write_text(yaml.safe_dump(data))
    code, text, err = run_cli("check", out, spec)
    assert code == 0, text + err
    data["observer"]["Qp"] = 2e-2
    spec.write_text(yaml.safe_dump(data))
    code, text, err = run_cli("check", out, spec)
    assert code == 1 and "changed since generation in what the code is made from" in text


def test_check_on_a_resealed_banner_with_a_forged_precision_is_a_finding(tmp_path):
    from hcsynth.backends.cfamily import seal

    out = tmp_path / "g"
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out)
    assert code == 0, err
    for f in out.iterdir():  # every file forged and resealed: their banners agree on "quad"
        text = f.read_text().replace("precision:     double", "precision:     quad")
        text = re.sub(r"content sha256: [0-9a-f]{64}", "content sha256: " + "0" * 64, text, count=1)
        f.write_text(seal(text))
    code, out_text, err = run_cli("check", out, EXAMPLES / "paper-hc-p5.yaml")
    assert code == 1 and "unknown precision 'quad'" in out_text and "Traceback" not in err
