"""hcsynth/verify.py: the compiled code against the Python reference."""

from __future__ import annotations

import numpy as np
import os
import pytest
import shutil
import subprocess

from conftest import EXAMPLES, ROOT, run_cli


def test_verify_command_exits_1_when_the_code_disagrees(tmp_path):
    shutil.copytree(ROOT / "templates", tmp_path / "templates")
    t = tmp_path / "templates" / "common" / "step.j2"
    t.write_text(t.read_text().replace("{{ lv.u }} = u;  /*", "{{ lv.u }} = u * 1.0001;  /*"))
    env = dict(HCSYNTH_TEMPLATES=str(tmp_path / "templates"))
    import sys

    p = subprocess.run([sys.executable, str(ROOT / "cli.py"), "verify", str(EXAMPLES / "paper-hc-p5.yaml")],
                       capture_output=True, text=True, env={**os.environ, **env, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 1, p.stdout + p.stderr
    assert "FAIL" in p.stdout and len(p.stderr.strip().splitlines()) == 1


def test_verify_command_passes_on_an_example():
    code, out, err = run_cli("verify", EXAMPLES / "paper-hc-p5.yaml", "--target", "all")
    assert code == 0, out + err
    assert out.count(" ok") == 4


def test_verify_compares_the_active_states_as_its_docstring_says():
    """Issue 22 item 6: verify's docstring said it compared active states; it compared commands and
    faults only. A compiled run whose active state differs is now a failed comparison."""
    from hcsynth.verify import _against_reference

    u, p, f = np.array([1.0, 2.0]), np.array([0.5, 0.25]), np.array([0, 0])
    assert _against_reference("x", "c", "double", (u, p, f), (u, p, f), 0.0).ok
    bad = _against_reference("x", "c", "double", (u, p, f), (u, p * (1 + 1e-9), f), 0.0)
    assert not bad.ok and bad.active_state_rel_diff == pytest.approx(1e-9, rel=1e-3)
