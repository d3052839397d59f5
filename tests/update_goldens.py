#!/usr/bin/env python3
"""The golden outputs in generated/: what hcsynth emits for every example.

    python tests/update_goldens.py            # check: exit 1 with a unified diff on a change
    python tests/update_goldens.py --update   # rewrite generated/ (review the diff, then commit
                                              # it saying why the output changed)

Per example ``generated/<example>/`` holds the sources of every shipped target in every
precision (``<target>-<precision>/``: the registered targets times the numerics, today
``c-double/``, ``c-float/``, ``eigen-double/``, ``eigen-float/``) and ``trajectory.csv``,
the Python reference's closed loop (every 10th sample).
"""

from __future__ import annotations

import difflib
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hcsynth import backends, design, load_spec, lower, simulate  # noqa: E402
from hcsynth.lower.numeric import NUMERICS  # noqa: E402

GOLDEN = ROOT / "generated"
VARIANTS = tuple((target, precision) for target in backends.TARGETS for precision in NUMERICS)
TRAJECTORY_EVERY = 10
UPDATE = "python tests/update_goldens.py --update"


def trajectory_csv(d) -> str:
    tr = simulate(d)
    rows = ["t,r,F,u"]
    for k in range(0, len(tr.t), TRAJECTORY_EVERY):
        rows.append(f"{tr.t[k]:.4f},{tr.r[k]:.6g},{tr.F[k]:.12g},{tr.u[k]:.12g}")
    return "\n".join(rows) + "\n"


def expected(examples=None) -> dict[str, str]:
    """{path relative to generated/: text} for every example (or the named ones)."""
    out = {}
    for path in sorted((ROOT / "examples").glob("*.yaml")):
        if examples and path.stem not in examples:
            continue
        d = design(load_spec(path))
        for target, precision in VARIANTS:
            for fname, text in backends.render(lower(d, precision), target, spec_file=path.name).items():
                out[f"{path.stem}/{target}-{precision}/{fname}"] = text
        out[f"{path.stem}/trajectory.csv"] = trajectory_csv(d)
    return out


def source_diffs(want: dict[str, str]) -> list[str]:
    """Unified diffs of the generated sources against generated/ (trajectories excluded)."""
    problems = []
    for rel, text in sorted(want.items()):
        if rel.endswith(".csv"):
            continue
        f = GOLDEN / rel
        have = f.read_text() if f.exists() else ""
        if have != text:
            problems.append("".join(difflib.unified_diff(have.splitlines(True), text.splitlines(True),
                                                         f"generated/{rel} (golden)", f"{rel} (now)")))
    return problems


def update(want: dict[str, str]) -> None:
    if GOLDEN.exists():
        for p in GOLDEN.iterdir():
            if p.is_dir():
                shutil.rmtree(p)
    for rel, text in want.items():
        f = GOLDEN / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)


def main(argv) -> int:
    want = expected()
    if "--update" in argv:
        update(want)
        print(f"wrote {len(want)} files under generated/")
        return 0
    problems = source_diffs(want)
    for p in problems:
        print(p)
    if problems:
        print(f"{len(problems)} golden files differ; if the change is intended: {UPDATE}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
