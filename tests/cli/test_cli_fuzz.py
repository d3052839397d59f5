"""The spec loader under random mutations of valid specs (tests/fuzz_spec.py): never a
traceback, a hang or an exit code other than 0/2."""

import fuzz_spec
import random
import time
import yaml

from conftest import run_cli


def test_a_thousand_mutated_specs_end_in_a_design_or_one_error():
    failures = fuzz_spec.run(1000, seed=20261215)
    assert not failures, "\n".join(failures[:10])


def test_mutated_spec_files_exit_0_or_2_with_one_line(tmp_path):
    rng = random.Random(7)
    base = fuzz_spec.examples()
    for i in range(12):
        case = fuzz_spec.mutate(rng.choice(base), rng)
        p = tmp_path / f"case{i}.yaml"
        try:
            p.write_text(yaml.safe_dump(case))
        except (yaml.YAMLError, OverflowError, ValueError):
            continue
        t0 = time.perf_counter()
        code, _, err = run_cli("design", p)
        assert time.perf_counter() - t0 < 5 + 3  # the 5 s bound, plus the interpreter's start
        assert code in (0, 2) and "Traceback" not in err, (case, err)
        assert code == 0 or len(err.strip().splitlines()) == 1, err
