"""compare, safe generation, warnings, help: the command line engineers use every day."""

import json
import os
import struct
import zlib
from pathlib import Path

import pytest

from hcsynth import backends
from hcsynth.errors import SpecError

from conftest import EXAMPLES, make_design, render, run_cli, spec_dict

PAPER = sorted(EXAMPLES.glob("paper-*.yaml"))


def png_ok(path):
    """A valid, non-empty PNG: signature, IHDR with a real size, and every chunk's CRC."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])
        assert zlib.crc32(kind + body) == crc
        chunks.append((kind, body))
        pos += 12 + n
    w, h = struct.unpack(">II", chunks[0][1][:8])
    assert chunks[0][0] == b"IHDR" and w > 300 and h > 200 and chunks[-1][0] == b"IEND"
    assert sum(len(b) for k, b in chunks if k == b"IDAT") > 10000


def test_compare_reproduces_the_papers_nine_designs_in_one_command(tmp_path):
    assert len(PAPER) == 9
    png, csv = tmp_path / "fig11.png", tmp_path / "cmp.csv"
    code, out, err = run_cli("compare", *PAPER, "--plot", png, "--csv", csv)
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 2 + 9
    assert all(m in out for m in ("hunt_crossley", "kelvin_boltzmann", "elastic"))
    assert err == ""  # no progress when stderr is not a terminal
    png_ok(png)
    assert len(csv.read_text().splitlines()) == 10


def test_compare_json_rows_match_simulate_and_design(tmp_path):
    code, out, err = run_cli("compare", EXAMPLES / "paper-hc-p5.yaml", EXAMPLES / "paper-kb-p5.yaml", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["hcsynth_version"] and doc["format_version"] >= 3
    rows = doc["rows"]
    assert [r["name"] for r in rows] == ["paper_hc_p5", "paper_kb_p5"]
    _, sim, _ = run_cli("simulate", EXAMPLES / "paper-kb-p5.yaml", "--json")
    _, des, _ = run_cli("design", EXAMPLES / "paper-kb-p5.yaml", "--json")
    sim, des = json.loads(sim), json.loads(des)
    from hcsynth.sim.metrics import Metrics  # noqa: F401  (the metric keys are shared)

    for k in ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n"):
        assert rows[1][k] == sim[k]
    assert sim["name"] == "paper_kb_p5" and sim["hcsynth_version"] and sim["format_version"] >= 1
    assert set(sim["safety"]) >= {"faults_seen", "saturated_s", "out_of_contact_s", "peak_n", "force_max_n",
                                  "contact_loss", "force_limit", "saturated", "unstable"}
    assert rows[1]["gain_margin_db"] == des["margins"]["gain_margin_db"]
    assert rows[1]["phase_margin_deg"] == des["margins"]["phase_margin_deg"]


def test_compare_stops_at_a_bad_spec_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: 1\n")
    code, out, err = run_cli("compare", EXAMPLES / "paper-hc-p5.yaml", bad)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "bad.yaml" in err


@pytest.mark.parametrize("cmd", ["design", "simulate", "generate", "verify", "compare"])
def test_every_command_has_help_with_an_example(cmd):
    code, out, _ = run_cli(cmd, "--help")
    assert code == 0 and "example: hcsynth " + cmd in out


def test_generate_refuses_foreign_files_unless_forced(tmp_path):
    out = tmp_path / "ctl"
    out.mkdir()
    (out / "main.c").write_text("int main(void) { return 0; }\n")
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out)
    assert code == 2 and "main.c" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["main.c"]
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out, "--force")
    assert code == 0, err
    assert (out / "main.c").read_text() == "int main(void) { return 0; }\n"  # untouched: not ours
    assert (out / "paper_hc_p5.c").exists()


def test_hand_edited_generated_file_is_never_overwritten_without_force(tmp_path):
    out = tmp_path / "ctl"
    assert run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out)[0] == 0
    c = out / "paper_hc_p5.c"
    edited = c.read_text().replace("return s->faults;", "return s->faults; /* my fix */")
    c.write_text(edited)
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out)
    assert code == 2 and "paper_hc_p5.c" in err and "edited" in err
    assert c.read_text() == edited
    # regenerating over unedited output is fine
    assert run_cli("generate", EXAMPLES / "paper-kb-p5.yaml", "-o", tmp_path / "kb")[0] == 0
    assert run_cli("generate", EXAMPLES / "paper-kb-p5.yaml", "-o", tmp_path / "kb")[0] == 0
    assert run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out, "--force")[0] == 0
    assert "my fix" not in c.read_text()


@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_generation_leaves_the_target_unchanged(tmp_path, existing):
    d = make_design()
    out = tmp_path / "ctl"
    if existing:
        backends.write(render(make_design(poles=[-2.0, -2.0]), "c"), str(out))
    before = {p.name: p.read_bytes() for p in out.iterdir()} if existing else None
    with pytest.raises(OSError, match="simulated failure"):
        backends.write(render(d, "c"), str(out), _fail_after=1)
    if existing:
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    else:
        assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == (["ctl"] if existing else [])  # no temporary left


def test_generate_into_a_file_is_refused(tmp_path):
    f = tmp_path / "x"
    f.write_text("hello")
    with pytest.raises(SpecError, match="a file, not a folder"):
        backends.write({"a.c": ""}, str(f))


def test_unwise_designs_pass_with_a_clear_warning(tmp_path):
    import yaml

    d = spec_dict()
    d["design"] = {"poles": [-900.0, -900.0]}  # faster than a tenth of the 1 kHz sample rate
    spec = tmp_path / "fast.yaml"
    spec.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("design", spec)
    assert code == 0
    assert "warning" in err and "faster than a tenth of the sample rate" in err
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", tmp_path / "g")
    assert code == 0 and "warning" not in err  # the example has limits and healthy margins
    code, _, err = run_cli("generate", spec, "-o", tmp_path / "g2")
    assert code == 0 and "no limits.u_max" in err


def test_low_margins_warn():
    from hcsynth.cli.report import warnings_for

    d = make_design("kelvin_boltzmann", [-20.0, -20.0, -100.0])
    texts = warnings_for(d)
    assert d.margins.gain_margin_db < 10 and d.margins.phase_margin_deg < 30
    assert any("gain margin" in t and "under 10 dB" in t for t in texts)
    assert any("phase margin" in t and "under 30 deg" in t for t in texts)
    assert warnings_for(make_design("hunt_crossley")) == []


def test_progress_shows_on_a_terminal_only():
    import io

    from hcsynth.cli.progress import Progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty, pipe = Tty(), io.StringIO()
    Progress(stream=tty)("[1/9] paper-hc-p2.yaml")
    Progress(stream=pipe)("[1/9] paper-hc-p2.yaml")
    Progress(quiet=True, stream=tty)("hidden")
    assert "[1/9] paper-hc-p2.yaml" in tty.getvalue() and "hidden" not in tty.getvalue()
    assert pipe.getvalue() == ""


def test_a_folder_named_like_a_generated_file_is_refused_even_with_force(tmp_path):
    out = tmp_path / "out"
    (out / "paper_hc_p5.c").mkdir(parents=True)
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out, "--force")
    assert code == 2 and "Traceback" not in err
    assert "paper_hc_p5.c" in err and "non-file" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["paper_hc_p5.c"]  # nothing half-written
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary left


def test_a_mixed_set_is_refused_and_force_replaces_it_whole(tmp_path):
    out = tmp_path / "ctl"
    hc, kb = render(make_design(), "c"), render(make_design(poles=[-2.0, -2.0]), "c")
    backends.write(hc, str(out))
    name = sorted(hc)[0]
    (out / name).write_text(kb[name] if name in kb else "")  # what a run killed half-way could leave
    assert name in kb  # same file names, other spec
    with pytest.raises(SpecError, match="a mixed set generated from different specs"):
        backends.write(hc, str(out))
    backends.write(hc, str(out), force=True)
    assert {p.name: p.read_text() for p in out.iterdir()} == hc


def test_replacing_a_set_swaps_the_whole_folder_and_keeps_other_files(tmp_path):
    out = tmp_path / "ctl"
    backends.write(render(make_design(poles=[-2.0, -2.0]), "c"), str(out))
    (out / "README.md").write_text("my notes")
    old_inode = os.stat(out).st_ino
    new = render(make_design(), "c")
    backends.write(new, str(out))
    assert os.stat(out).st_ino != old_inode  # one rename swapped the folder: no moment holds a mixed set
    assert (out / "README.md").read_text() == "my notes"
    assert {p.name: p.read_text() for p in out.iterdir() if p.name != "README.md"} == new
    assert [p.name for p in tmp_path.iterdir()] == ["ctl"]


def test_a_killed_runs_temporary_is_cleaned_up(tmp_path):
    out = tmp_path / "ctl"
    stale = tmp_path / ".ctl.hcsynth-killed"
    stale.mkdir()
    (stale / "half.c").write_text("/* half */")
    backends.write(render(make_design(), "c"), str(out))
    assert [p.name for p in tmp_path.iterdir()] == ["ctl"]


def _write_many(args):
    files, out, n = args
    for _ in range(n):
        backends.write(files, out)


def test_concurrent_generations_never_mix(tmp_path):
    import multiprocessing as mp

    out = str(tmp_path / "ctl")
    a, b = render(make_design(), "c"), render(make_design(poles=[-2.0, -2.0]), "c")
    assert set(a) == set(b) and a != b
    ctx = mp.get_context("fork")
    for _ in range(20):
        procs = [ctx.Process(target=_write_many, args=((f, out, 3),)) for f in (a, b)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
            assert p.exitcode == 0
        got = {p.name: p.read_text() for p in Path(out).iterdir()}
        assert got in (a, b)  # one whole set, never a mix
    assert [p.name for p in tmp_path.iterdir()] == ["ctl"]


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


def test_output_paths_that_are_folders_or_dangling_links_are_refused(tmp_path):
    spec = EXAMPLES / "paper-hc-p5.yaml"
    (tmp_path / "d").mkdir()
    code, _, err = run_cli("simulate", spec, "--csv", tmp_path / "d")
    assert code == 2 and "a folder, not a file" in err and len(err.strip().splitlines()) == 1
    assert list((tmp_path / "d").iterdir()) == []
    dangling = tmp_path / "dang"
    dangling.symlink_to(tmp_path / "missing" / "x")
    code, _, err = run_cli("generate", spec, "-o", dangling)
    assert code == 2 and "a dangling symbolic link" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "missing").exists()  # nothing created where the link points


def test_generate_through_a_link_to_a_folder_keeps_the_link(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    for _ in range(2):  # new, then replacing the set
        assert run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", link)[0] == 0
    assert link.is_symlink() and (real / "paper_hc_p5.c").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]
