"""The hardening corpus (issue 28), in the suite: every reproducer of tests/corpus/cases.yaml
and a dozen mutated specs (tests/run_corpus.py runs more by hand: --mutations N --seed S),
each in its own process with a timeout: the expected exit, one line naming the field on
exit 2, never a traceback, never past 15 s."""

import pytest
import random
import run_corpus
import yaml


CASES = yaml.safe_load(run_corpus.CASES.read_text())


_rng = random.Random(0)


_clean = {"name": "robust", "base": "robust-hc-p5", "set": {}, "args": ["robustness", "--samples", "4"]}


MUTATED = [run_corpus.mutate(_clean, _rng) for _ in range(12)]


@pytest.mark.parametrize("case", CASES + MUTATED, ids=lambda c: c["name"])
def test_the_corpus_case_ends_as_it_must(case, tmp_path):
    spec = tmp_path / "case.yaml"
    spec.write_text(run_corpus.spec_text(case))
    args = [case["args"][0], str(spec), *[str(tmp_path / ("y" * 300)) if x == "@LONG" else x
                                          for x in case["args"][1:]]]
    code, out, err, seconds = run_corpus.run(args, run_corpus.TIMEOUT_S)
    assert not run_corpus.problems(case, code, out, err, seconds, run_corpus.TIMEOUT_S)


def test_the_corpus_runner_sees_a_failure():
    """The checks can fail: a traceback, a wrong exit, an unnamed field, a timeout."""
    case = {"exit": 2, "field": "uncertainty.x"}
    assert run_corpus.problems(case, 2, "", "Traceback (most recent call last):\nValueError", 0.1, 15)
    assert run_corpus.problems(case, 0, "", "", 0.1, 15)
    assert run_corpus.problems(case, 2, "", "hcsynth: a.yaml: other: found x", 0.1, 15)
    assert run_corpus.problems(case, None, "", "", 15.0, 15) == ["ran past 15 s"]
    assert not run_corpus.problems(case, 2, "", "hcsynth: a.yaml: uncertainty.x: found y; allowed: z", 0.1, 15)
