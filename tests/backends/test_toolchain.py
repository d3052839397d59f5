"""hcsynth/backends/toolchain.py: the compiler lookup."""

import shutil

from conftest import EXAMPLES, run_cli


def test_a_compiler_that_is_missing_or_not_for_this_host_is_one_line(monkeypatch, tmp_path):
    """Issue 28: CC=/nonexistent/cc or a cross compiler ended in FileNotFoundError tracebacks; the
    robustness engine's auto choice falls back to numpy when the compiler's output cannot load."""
    from hcsynth.robust import engine

    for cc in ("/nonexistent/cc", "arm-none-eabi-gcc"):
        if cc != "/nonexistent/cc" and shutil.which(cc) is None:
            continue
        monkeypatch.setenv("CC", cc)
        code, _, err = run_cli("verify", EXAMPLES / "paper-hc-p5.yaml", "--target", "c", "--precision", "double")
        assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert not engine.c_engine_available()
    code, out, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "4")
    assert code == 0 and "engine numpy" in out, err
    code, _, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "4", "--engine", "c")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
