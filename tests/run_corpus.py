"""Run the hardening corpus (tests/corpus/cases.yaml) and mutated variants of its specs through
the command line, each in its own process with a timeout: every case must end with its
expected exit code, an exit 2 in exactly one line on stderr naming the field, never a
traceback, never past the timeout.

    python tests/run_corpus.py [--mutations N] [--seed S] [--timeout SECONDS]
"""

from __future__ import annotations

import argparse
import copy
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CASES = Path(__file__).parent / "corpus" / "cases.yaml"
TIMEOUT_S = 15.0


def _set(data: dict, dotted: str, value) -> None:
    keys = dotted.split(".")
    for k in keys[:-1]:
        data = data.setdefault(k, {})
    data[keys[-1]] = value


def spec_text(case: dict) -> str:
    data = yaml.safe_load((ROOT / "examples" / f"{case['base']}.yaml").read_text())
    for k, v in (case.get("set") or {}).items():
        _set(data, k, copy.deepcopy(v))
    return yaml.safe_dump(data)


def run(args: list[str], timeout: float) -> tuple[int | None, str, str, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.monotonic()
    try:
        p = subprocess.run([sys.executable, str(ROOT / "cli.py"), *args], capture_output=True, text=True,
                           timeout=timeout, env=env, stdin=subprocess.DEVNULL)
        return p.returncode, p.stdout, p.stderr, time.monotonic() - t0
    except subprocess.TimeoutExpired:
        return None, "", "", time.monotonic() - t0


def problems(case: dict, code, out: str, err: str, seconds: float, timeout: float) -> list[str]:
    """What is wrong with one run (empty: fine)."""
    bad = []
    if code is None:
        return [f"ran past {timeout:g} s"]
    if "Traceback" in err:
        bad.append("a traceback: " + err.strip().splitlines()[-1][:200])
    if "RuntimeWarning" in err:
        bad.append("a numpy warning on stderr: " + next(ln for ln in err.splitlines() if "RuntimeWarning" in ln)[:200])
    if code not in (0, 1, 2):
        bad.append(f"exit {code}")
    want = case.get("exit")
    if want is not None and code != want:
        bad.append(f"exit {code}, expected {want}: {err.strip()[-300:]}")
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if not ln.startswith(("warning", "robustness:"))
                 and ": warning: " not in ln]
        if len(lines) != 1:
            bad.append(f"{len(lines)} error lines on stderr: {err.strip()[-300:]}")
        if case.get("field") and case["field"] not in err:
            bad.append(f"the field {case['field']!r} not named: {err.strip()[-300:]}")
    for stream, text in (("stdout", out), ("stderr", err)):
        if case.get(stream) and case[stream] not in text:
            bad.append(f"{case[stream]!r} not in {stream}: {text.strip()[-300:]}")
    return bad


def mutate(case: dict, rng: random.Random) -> dict:
    """A case with one more key of its spec replaced by a hostile value (types, signs, extremes)."""
    values = [-1, 0, 1e308, -1e308, 1e-320, float("nan"), "x", [], {}, None, True, 2**64, 1.5, "1e3",
              [1.0, 2.0], [20.0, 2.0], [2.0] * 70, {"dist": "uniform", "low": 1, "high": 0},
              {"dist": "choice", "values": []}, {"dist": "normal", "mean": 1, "std": -1}, {"population": "x.yaml"}]
    keys = ["operating_point.schedule", "operating_point.schedule_on", "uncertainty.tissue",
            "design.reference_filter", "observer.gain", "uncertainty.overshoot_n", "uncertainty.samples", "uncertainty.robot.gain", "uncertainty.robot.delay_samples",
            "uncertainty.sensor.noise_std", "uncertainty.reference.final", "uncertainty.tissue.K",
            "uncertainty.tissue.beta", "simulation.duration", "simulation.noise_std", "simulation.delay_samples",
            "robot.delay_samples", "operating_point.force", "observer.R", "limits.u_max", "uncertainty.seed"]
    m = copy.deepcopy(case)
    key, value = rng.choice(keys), rng.choice(values)
    m["name"] = f"{key}={value!r}"[:36]
    m.setdefault("set", {})
    m["set"][key] = value
    for k in ("exit", "field", "stdout", "stderr"):
        m.pop(k, None)
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutations", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=TIMEOUT_S)
    a = ap.parse_args(argv)
    cases = yaml.safe_load(CASES.read_text())
    rng = random.Random(a.seed)
    clean = {"name": "robust", "base": "robust-hc-p5", "set": {}, "args": ["robustness", "--samples", "4"]}
    cases = cases + [mutate(clean, rng) for _ in range(a.mutations)]
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        for i, case in enumerate(cases):
            spec = Path(tmp, f"case{i}.yaml")
            spec.write_text(spec_text(case))
            args = [case["args"][0], str(spec),
                    *[str(Path(tmp, "y" * 300)) if x == "@LONG" else x for x in case["args"][1:]]]
            code, out, err, seconds = run(args, a.timeout)
            bad = problems(case, code, out, err, seconds, a.timeout)
            failures += bool(bad)
            print(f"{'FAIL' if bad else 'ok  '} {case['name']:<36} exit {code} in {seconds:5.1f} s"
                  + ("".join(f"\n       {b}" for b in bad)))
    print(f"{len(cases) - failures} passed, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
