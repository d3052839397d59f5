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
