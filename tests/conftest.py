"""Shared helpers: the example specs, and specs built from small overrides."""

from __future__ import annotations

import copy
import os
import sys
from pathlib import Path

# pytest-xdist runs the tests in parallel processes: each keeps its linear algebra to one thread
# (set before numpy loads its BLAS; the CLI processes the tests start inherit it), else three
# workers' BLAS threads contend for two cores
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(ROOT))

from hcsynth import backends, design, load_spec, lower, parse_spec  # noqa: E402
from hcsynth.backends.python import PythonController  # noqa: E402

HC_TISSUE = {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23}
BASE = {
    "name": "t_hc",
    "sample_time": 0.001,
    "robot": {"velocity_damping": 0.05},
    "contact": dict(HC_TISSUE),
    "operating_point": {"force": 5.0},
    "design": {"poles": [-5.0, -5.0]},
    "observer": {"Qx": 1.0e-6, "Qp": 1.0e-2, "R": 0.005},
}
CONTACTS = {
    "hunt_crossley": dict(HC_TISSUE),
    "kelvin_boltzmann": {"model": "kelvin_boltzmann", "K": 636.05, "eta": 156.92, "gamma": 0.052},
    "kelvin_voigt": {"model": "kelvin_voigt", "K": 629.11, "b": 112.72},
    "elastic": {"model": "elastic", "K": 628.92},
    # the paper's tissue stiffness, relaxing to a third of its instantaneous response in 0.5 s
    "qlv": {"model": "qlv", "K": 2000.0, "eta": 3000.0, "gamma": 0.5, "beta": 1.23},
}


def spec_dict(**over) -> dict:
    d = copy.deepcopy(BASE)
    for k, v in over.items():
        d[k] = v
    return d


def make_spec(model: str = "hunt_crossley", poles=None, **over):
    d = spec_dict(**over)
    d["contact"] = dict(CONTACTS[model]) if "contact" not in over else over["contact"]
    if poles is None:
        poles = [-5.0, -5.0, -25.0] if d["contact"]["model"] in ("kelvin_boltzmann", "qlv") else [-5.0, -5.0]
    d["design"] = {**over.get("design", {}), "poles": over.get("design", {}).get("poles", poles)}
    return parse_spec(yaml.safe_dump(d), source="<test>")


def make_design(model: str = "hunt_crossley", poles=None, **over):
    return design(make_spec(model, poles, **over))


def example_paths():
    return sorted(EXAMPLES.glob("*.yaml"))


@pytest.fixture(scope="session")
def example_designs():
    return {p.stem: design(load_spec(p)) for p in example_paths()}


def run_cli(*args, cwd=None, timeout=600):
    """Run the CLI in a process of its own, as a user would: (returncode, stdout, stderr).

    The process is forked from a server that has imported hcsynth once (tests/cli_server.py);
    HCSYNTH_TEST_SUBPROCESS=1 starts a fresh interpreter for each run instead."""
    import subprocess
    import tempfile

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    args = [str(a) for a in args]
    if os.environ.get("HCSYNTH_TEST_SUBPROCESS") == "1":
        p = subprocess.run([sys.executable, str(ROOT / "cli.py"), *args], capture_output=True, text=True,
                           cwd=cwd or ROOT, env=env, timeout=timeout)
        return p.returncode, p.stdout, p.stderr
    umask = os.umask(0o022)
    os.umask(umask)
    with _SERVER_LOCK, tempfile.TemporaryDirectory(prefix="hcsynth-cli-") as tmp:
        out, err = os.path.join(tmp, "out"), os.path.join(tmp, "err")
        reply = _server().ask({"args": args, "cwd": str(cwd or ROOT), "env": env, "umask": umask,
                               "timeout": timeout, "out": out, "err": err})
        if reply.get("timeout"):
            raise subprocess.TimeoutExpired(["hcsynth", *args], timeout)
        read = [Path(f).read_bytes().decode("utf-8", errors="replace") if os.path.exists(f) else "" for f in (out, err)]
    return reply["code"], read[0].replace("\r\n", "\n"), read[1].replace("\r\n", "\n")


class _Server:
    def __init__(self):
        import subprocess

        self.proc = subprocess.Popen([sys.executable, "-u", str(ROOT / "tests" / "cli_server.py")],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     env=dict(os.environ, PYTHONPATH=str(ROOT)), cwd=ROOT)

    def ask(self, req: dict) -> dict:
        import json

        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the CLI fork server ended (exit {self.proc.wait()})")
        return json.loads(line)


_SERVER = []
_SERVER_LOCK = __import__("threading").Lock()


def _server() -> _Server:
    if not _SERVER or _SERVER[0].proc.poll() is not None:
        _SERVER[:] = [_Server()]
    return _SERVER[0]


def reference(d, precision=None, batch=None):
    """The Python reference controller of design ``d``."""
    return PythonController(lower(d, precision), batch=batch)


def render(d, target="c", precision=None):
    """The generated files of design ``d``: {name: text}."""
    return backends.render(lower(d, precision), target)


def zwick_dir() -> Path:
    """The measured relaxation tests (docs/data.md): $HCSYNTH_SHARED_DATA/relaxation-zwick or
    ../shared/data/relaxation-zwick beside the repository. Missing: a failure under CI (CI has
    them), a skip that says so elsewhere (a clone without them)."""
    import pytest

    base = Path(os.environ.get("HCSYNTH_SHARED_DATA", ROOT.parent / "shared" / "data")) / "relaxation-zwick"
    if not base.is_dir():
        why = (f"the measured tissue tests are missing: {base} (docs/data.md; ../shared/data beside the "
               f"repository, or set HCSYNTH_SHARED_DATA)")
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)
    return base


TRUTH = {  # the paper's Table 2 means
    "elastic": {"K": 628.92},
    "maxwell": {"b": 349.58, "alpha": 0.27},
    "kelvin_voigt": {"K": 629.11, "b": 112.72},
    "kelvin_boltzmann": {"K": 636.05, "eta": 156.92, "gamma": 0.052},
    "hunt_crossley": {"K": 2000.0, "lambda": 40000.0, "beta": 1.23},
    "qlv": {"K": 2000.0, "eta": 3000.0, "gamma": 0.5, "beta": 1.23},  # instantaneous 3x the relaxed response
}


NOISE = 0.01  # N: a six-axis sensor of the ATI Mini45 class


@pytest.fixture(scope="session")
def synthetic(tmp_path_factory):
    """A relaxation test of every law at its Table 2 parameters (relaxation-test, noise 0.01 N, seed 3)."""
    out = {}
    for model, params in TRUTH.items():
        path = tmp_path_factory.mktemp("relax") / f"{model}.csv"
        code, _, err = run_cli("relaxation-test", "--tissue", model, *[f"{k}={v}" for k, v in params.items()],
                               "--noise", NOISE, "--seed", 3, "-o", path)
        assert code == 0, err
        out[model] = path
    return out


@pytest.fixture(scope="session")
def scheduled_design():
    """The design of examples/hc-p5-scheduled.yaml (gain scheduling over 2-20 N)."""
    return design(load_spec(EXAMPLES / "hc-p5-scheduled.yaml"))
