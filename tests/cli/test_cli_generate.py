"""`hcsynth generate` and the files it writes, end to end: atomic folders, foreign and edited files,
links, umask, unwritable places."""

import os
import pytest
import stat
from pathlib import Path

from hcsynth import backends
from hcsynth.errors import SpecError

from conftest import EXAMPLES, make_design, render, run_cli
from helpers import one_line_exit_2


def _write_many(args):
    files, out, n = args
    for _ in range(n):
        backends.write(files, out)


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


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


def test_unwritable_output_is_one_line(tmp_path):
    code, _, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--csv", tmp_path / "nope" / "x.csv")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_fifo_or_a_device_link_in_the_output_folder_neither_blocks_nor_reads_forever(tmp_path):
    import os

    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "pipe")
    os.symlink("/dev/zero", out / "zero")
    err = one_line_exit_2(["generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out], "-o")
    assert "pipe" in err and "zero" in err


def test_an_unwritable_output_folder_is_one_line_and_leaves_what_was_there(tmp_path, monkeypatch, capsys):
    """A read-only parent, or a folder the process may not write (root ignores mode bits, so the
    system's refusal is simulated where it is raised: at the temporary folder, at a file)."""
    import errno

    from hcsynth import files
    from hcsynth.cli.main import main

    def refuse(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(files.tempfile, "mkdtemp", refuse)
    assert main(["generate", str(EXAMPLES / "paper-hc-p5.yaml"), "-o", str(tmp_path / "new")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "-o" in err and "cannot be written" in err
    assert not (tmp_path / "new").exists()
    monkeypatch.undo()
    out = tmp_path / "ctl"
    assert main(["generate", str(EXAMPLES / "paper-hc-p5.yaml"), "-o", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    monkeypatch.setattr(files, "_write", refuse)
    assert main(["generate", str(EXAMPLES / "paper-kb-p5.yaml"), "-o", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ctl.hcsynth-")]  # no temporary left


def test_every_output_path_is_checked_before_any_work(tmp_path):
    ok = tmp_path / "ok.csv"
    code, _, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "4", "--csv", ok,
                           "--emit-worst", tmp_path / "missing" / "x.yaml")
    assert code == 2 and "--emit-worst" in err and not ok.exists()
    code, _, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--csv", tmp_path, "--fail-on", "none")
    assert code == 2 and "a folder, not a file" in err
