"""The public Python API (hcsynth/__init__.py): its help, its docstring examples, what it writes."""

import doctest
import importlib
import os
import pydoc
import pytest

import hcsynth

from conftest import EXAMPLES, ROOT, run_cli


def test_help_documents_the_api():
    text = pydoc.render_doc(hcsynth, renderer=pydoc.plaintext)
    for name in hcsynth.__all__:
        assert name in text or (name == "__version__" and f"VERSION\n    {hcsynth.__version__}" in text), name
    for name in ("load_spec", "spec_from_dict", "design", "simulate", "generate", "verify", "lower", "certify"):
        doc = getattr(hcsynth, name).__doc__
        assert "Examples" in doc or ">>>" in doc, name


@pytest.mark.parametrize("module", ["hcsynth", "hcsynth.spec", "hcsynth.control.design", "hcsynth.sim.simulate",
                                    "hcsynth.verify", "hcsynth.lower.model", "hcsynth.analysis.certify",
                                    "hcsynth.robust.run", "hcsynth.tuning.search"])
def test_docstring_examples_run(module, monkeypatch):
    monkeypatch.chdir(ROOT)
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result


def test_generate_writes_what_the_cli_writes(tmp_path):
    from conftest import run_cli

    spec = hcsynth.load_spec(EXAMPLES / "paper-kb-p5.yaml")
    paths = hcsynth.generate(spec, str(tmp_path / "api"), precision="float")
    assert run_cli("generate", EXAMPLES / "paper-kb-p5.yaml", "-o", tmp_path / "cli", "--precision", "float")[0] == 0
    assert [os.path.basename(p) for p in paths] == sorted(os.listdir(tmp_path / "cli"))
    for p in paths:
        assert open(p, "rb").read() == (tmp_path / "cli" / os.path.basename(p)).read_bytes()


def test_the_api_refuses_bad_arguments_naming_them():
    import numpy as np

    import hcsynth

    spec = hcsynth.load_spec(EXAMPLES / "robust-hc-p5.yaml")
    for kw, field in ((dict(samples=0), "uncertainty.samples"), (dict(samples=2.5), "uncertainty.samples"),
                      (dict(seed=-1), "uncertainty.seed"), (dict(engine="gpu"), "engine"),
                      (dict(workers=-1), "workers")):
        with pytest.raises(hcsynth.SpecError, match=field):
            hcsynth.robustness(spec, **{"engine": "numpy", **kw})
    r = hcsynth.robustness(spec, samples=np.int64(3), seed=np.int64(2), engine="numpy")  # numpy integers are integers
    assert r.summary["samples"] == 3 and r.summary["seed"] == 2
    d = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    for kw, field in ((dict(noise_std=-1), "simulation.noise_std"), (dict(duration=-1), "simulation.duration"),
                      (dict(delay_samples=-3), "simulation.delay_samples"),
                      (dict(robot_gain=float("nan")), "simulation.robot_gain")):
        with pytest.raises(hcsynth.SpecError, match=field):
            hcsynth.simulate(d, **kw)
    assert len(hcsynth.simulate(d, duration=np.float64(1.0)).t) == 1000
    s = hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml")
    with pytest.raises(hcsynth.SpecError, match="design.poles"):
        s.replace(poles=None)
    assert s.replace(poles=np.array([-6.0, -6.0])).poles == (-6 + 0j, -6 + 0j)


def test_certify_from_python_is_what_the_command_prints():
    import json

    cert = hcsynth.certify(hcsynth.design(hcsynth.load_spec(EXAMPLES / "robust-hc-p5.yaml")))
    code, out, err = run_cli("certify", EXAMPLES / "robust-hc-p5.yaml", "--json")
    assert code == 1, err  # refuted
    cli = json.loads(out)
    mine = hcsynth.certificate_json(cert)
    assert cli["verdict"] == mine["verdict"] == "refuted"
    assert cli["counterexample"] == json.loads(json.dumps(mine["counterexample"]))
    assert cli["box"] == json.loads(json.dumps(mine["box"]))
