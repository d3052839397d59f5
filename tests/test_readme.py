"""The README's examples, run as a newcomer would: every shown command prints what the
README shows, and the Python example runs."""

import glob
import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT, run_cli

README = (ROOT / "README.md").read_text()


def console_blocks():
    """(command words, expected output) for every `$ hcsynth ...` in a console block."""
    out = []
    for block in re.findall(r"```console\n(.*?)```", README, re.S):
        cmd, lines = None, []
        for line in block.splitlines() + ["$ end"]:
            if line.startswith("$ "):
                if cmd:
                    out.append((cmd, "\n".join(lines).strip("\n")))
                cmd, lines = line[2:].split(), []
            else:
                lines.append(line)
    return [(c, o) for c, o in out if c[0] == "hcsynth"]


BLOCKS = console_blocks()


def test_the_readme_shows_the_main_commands():
    shown = {c[1] for c, _ in BLOCKS}
    assert {"design", "simulate", "generate", "verify", "compare"} <= shown


@pytest.mark.parametrize("words,expected", BLOCKS, ids=[" ".join(c[1:3]) for c, _ in BLOCKS])
def test_each_readme_command_prints_what_the_readme_shows(words, expected, tmp_path):
    args = [w.replace("out/", f"{tmp_path}/out/") if w.startswith("out/") else w for w in words[1:]]
    args = [str(tmp_path / a) if a.endswith(".png") else a for a in args]
    if any(a.startswith("zwick/") for a in args):  # the measured tests' folder (docs/data.md)
        from conftest import zwick_dir

        args = [str(zwick_dir() / a[len("zwick/"):]) if a.startswith("zwick/") else a for a in args]
    for pattern in [a for a in args if "*" in a]:  # the shell expands the globs (from the repository's root)
        matches = sorted(os.path.relpath(p, ROOT) for p in glob.glob(str(ROOT / pattern)))
        assert matches, f"{pattern} matches nothing"
        i = args.index(pattern)
        args[i:i + 1] = matches
    code, out, err = run_cli(*args)
    assert code == 0, err
    assert out.strip("\n").replace(f"{tmp_path}/", "") == expected


def test_the_python_api_example_runs(tmp_path):
    code = re.search(r"## Python API\n\n```python\n(.*?)```", README, re.S).group(1)
    code = code.replace('"out/', f'"{tmp_path}/out/')
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    pm, mfe = (float(v) for v in p.stdout.split())
    assert 0 < pm < 90 and 0 < mfe < 1
    assert sorted(f.name for f in (tmp_path / "out" / "hc_p8").iterdir()) == \
        ["CMakeLists.txt", "paper_hc_p5.c", "paper_hc_p5.h"]


def test_the_first_command_is_setup_generate_verify():
    first = README.split("```sh\n", 1)[1].splitlines()[0]
    assert first.startswith("bash .ci/setup && .venv/bin/hcsynth generate examples/paper-hc-p5.yaml -o ")
    assert first.endswith("&& .venv/bin/hcsynth verify examples/paper-hc-p5.yaml")
    assert README.split("```sh\n", 1)[1].splitlines()[1] == "bash .ci/run"


def test_the_readme_c_api_is_the_generated_headers():
    """Every function the README's C API block declares is declared in the generated header."""
    from conftest import make_spec
    from hcsynth import backends, design, lower

    block = re.search(r"```c\ntypedef double hc_p5_real;(.*?)```", README, re.S).group(1)
    names = set(re.findall(r"\b(hc_p5_[a-z_]+)\(", block))
    assert {"hc_p5_init", "hc_p5_step", "hc_p5_faults", "hc_p5_active_state", "hc_p5_state_size"} <= names
    header = backends.render(lower(design(make_spec(name="hc_p5")), "double"), "c")["hc_p5.h"]
    for n in names:
        assert re.search(rf"\b{n}\(", header), n
