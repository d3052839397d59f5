"""A fuzz target for the spec loader: random mutations of valid specs (the examples) must
end in a design or in one HcsynthError (exit 2 on the command line), never in another
exception, and within 5 s each.

    python tests/fuzz_spec.py [--iterations N] [--seed S]

runs it standalone (the test suite runs a few hundred cases: tests/cli/test_cli_fuzz.py).
"""

from __future__ import annotations

import argparse
import copy
import random
import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hcsynth import yamlio  # noqa: E402
from hcsynth.control.design import design  # noqa: E402
from hcsynth.errors import HcsynthError  # noqa: E402
from hcsynth.spec import spec_from_dict  # noqa: E402

LIMIT_S = 5.0
VALUES = [None, True, False, 0, -1, 1, 2**70, 10**400, 0.0, -0.0, 1e-320, 5e-324, 1e-300, 1e300, 1.7e308, -1e308,
          float("inf"), float("-inf"), float("nan"), "", "x", "1e-6", "-5+2j", "nan", [], [1.0], [[[]]], {}, {"a": 1},
          {"dist": "uniform", "low": 2.0, "high": 1.0}, {"dist": "normal", "mean": 1.0, "std": 1e300},
          {"dist": "choice", "values": []}, "hunt_crossley", "qlv", "maxwell", "time_varying", "rest", "float",
          [-5.0, -5.0], [-1e-300, -1e-300], [-1e300, -5.0, -5.0], ["-5+2j", "-5-2j"], ["-5+2j", -5.0]]


def examples() -> list[dict]:
    return [yamlio.load(p.read_text()) for p in sorted((ROOT / "examples").glob("*.yaml"))]


def _paths(d, prefix=()):
    yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, prefix + (i,))


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def mutate(spec: dict, rng: random.Random) -> dict:
    """One to three random edits: a value replaced, a value scaled, a key removed or renamed,
    a sub-tree grafted from another place."""
    d = copy.deepcopy(spec)
    for _ in range(rng.randint(1, 3)):
        paths = [p for p in _paths(d) if p]
        path = rng.choice(paths)
        parent, key = _get(d, path[:-1]), path[-1]
        op = rng.random()
        if op < 0.45:
            parent[key] = copy.deepcopy(rng.choice(VALUES))
        elif op < 0.65 and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            try:
                parent[key] = parent[key] * rng.choice([-1, 0, 1e-12, 1e-6, 1e3, 1e12, 1e300])
            except OverflowError:  # a 400-digit integer met a float: keep the integer
                pass
        elif op < 0.8 and isinstance(parent, dict):
            v = parent.pop(key)
            if rng.random() < 0.5:
                parent[str(key) + rng.choice(["_", "s", "X"])] = v
        elif isinstance(parent, list):
            parent.append(copy.deepcopy(rng.choice(VALUES)))
        else:
            parent[key] = copy.deepcopy(_get(d, rng.choice(paths)))
    return d


class _Timeout(Exception):
    pass


def _alarm(_sig, _frame):
    raise _Timeout


def run(iterations: int, seed: int) -> list[str]:
    """The failures: each a line naming the case (seed, iteration) and what went wrong."""
    rng = random.Random(seed)
    base = examples()
    failures = []
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for i in range(iterations):
            case = mutate(rng.choice(base), rng)
            t0 = time.perf_counter()
            signal.setitimer(signal.ITIMER_REAL, LIMIT_S)
            try:
                design(spec_from_dict(case, source=f"<fuzz {seed}:{i}>"))
            except HcsynthError:
                pass
            except _Timeout:
                failures.append(f"case {seed}:{i}: over {LIMIT_S:g} s: {case!r:.300}")
            except Exception as e:  # noqa: BLE001  (what the target is for)
                failures.append(f"case {seed}:{i}: {e.__class__.__name__}: {e}: {case!r:.300}")
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            if time.perf_counter() - t0 > LIMIT_S:
                failures.append(f"case {seed}:{i}: took {time.perf_counter() - t0:.1f} s")
    finally:
        signal.signal(signal.SIGALRM, old)
    return failures


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    failures = run(a.iterations, a.seed)
    for f in failures:
        print(f)
    print(f"{a.iterations} mutated specs, {len(failures)} failures", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
